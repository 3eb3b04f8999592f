"""The intruder rule (docs/controller.md section 13): a barrier in V_i for intruders no faster
than the swarm's least kappa^alpha, which keeps every auxiliary outside a_I and the peers'
auxiliaries outside r^alpha (Theorem 13.1); a sidestep of the target for the rest, which never
moves it toward the threats (c . u^o <= 0)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from swarm_agent.core.control import auxiliary_command
from swarm_agent.core.intruders import (
    IntruderLinks,
    alerts,
    guarantee_speed_m_s,
    links,
    prediction_error_m,
    radii,
    sidestep,
)
from swarm_agent.core.params import ControlGains, SwarmGeometry, VehicleParams

GEOMETRY = SwarmGeometry(60.0, 4.0, 10.0, 20.0, 15.0, 0.1)
VEHICLE = VehicleParams(2.0, 1.0, 1.0, 10.0, 3.0, 0.5, 0.4, 0.3, 0.75)  # kappa^alpha 0.4: the bound
INNER, OUTER = 8.0, 14.0


def _gains(n):
    return ControlGains.of([VEHICLE] * n)


def _links(aux_rows, intruder, velocity, known=True, bound=VEHICLE.kappa_alpha_m_s):
    receiver = np.asarray(aux_rows)
    m = len(receiver)
    return links(receiver, np.repeat([intruder], m, axis=0), np.repeat([velocity], m, axis=0),
                 np.full(m, known), np.full(receiver.max() + 1, INNER), np.full(receiver.max() + 1, OUTER), bound)


def _command(aux, intruders, target=None, desired=None, law="eq23"):
    n = len(aux)
    target = aux.copy() if target is None else target
    desired = aux.copy() if desired is None else desired
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    receiver = np.array([i for i, _ in pairs], dtype=np.intp)
    heard = aux[[j for _, j in pairs]].reshape(-1, 2)
    return auxiliary_command(target, aux, desired, np.zeros((n, 2)), receiver, heard, _gains(n), GEOMETRY, law,
                             intruders)


def test_the_radii_add_the_offset_and_the_prediction_error_to_the_safe_distance():
    inner, outer = radii(10.0, np.array([22.5, 30.0]), prediction_error_m(3.0, 2.0), 5.5)
    assert prediction_error_m(3.0, 2.0) == pytest.approx(6.0)
    assert inner.tolist() == pytest.approx([38.5, 46.0])
    assert outer.tolist() == pytest.approx([44.0, 51.5])


def test_the_guarantee_speed_is_the_least_kappa_alpha_of_the_swarm():
    assert guarantee_speed_m_s(np.array([0.4, 0.15, 0.3])) == 0.15


def test_a_known_velocity_within_the_bound_is_a_barrier_and_a_faster_or_unknown_one_is_not():
    assert _links([0], (0.0, 0.0), (0.4, 0.0)).barrier.tolist() == [True]
    assert _links([0], (0.0, 0.0), (0.41, 0.0)).barrier.tolist() == [False]
    assert _links([0], (0.0, 0.0), (0.1, 0.0), known=False).barrier.tolist() == [False]


def test_a_barrier_intruder_within_its_band_pushes_the_auxiliary_straight_away_from_it():
    aux = np.array([[10.0, 0.0]])
    out = _command(aux, _links([0], (0.0, 0.0), (0.2, 0.0)))
    assert out.threat_gradient[0, 0] < 0 and out.threat_gradient[0, 1] == 0.0  # c points toward the intruder
    assert out.aux_velocity[0, 0] > 0.3  # away from it at nearly kappa^alpha
    far = _command(np.array([[OUTER + 0.1, 0.0]]), _links([0], (0.0, 0.0), (0.2, 0.0)))
    assert far.threat_gradient.tolist() == [[0.0, 0.0]]


def test_without_intruders_the_command_is_bit_for_bit_the_peers_alone():
    rng = np.random.default_rng(3)
    aux = rng.uniform(-15, 15, (4, 2))
    desired = rng.uniform(-30, 30, (4, 2))
    for law in ("eq23", "eq9", "budget"):
        plain = _command(aux, None, desired=desired, law=law)
        empty = _command(aux, IntruderLinks.none(), desired=desired, law=law)
        assert np.array_equal(plain.aux_velocity, empty.aux_velocity)
        assert np.array_equal(plain.target_velocity, empty.target_velocity)


def test_under_eq9_a_barrier_intruder_within_its_band_stops_tracking_as_a_peer_would():
    aux = np.array([[10.0, 0.0]])
    out = _command(aux, _links([0], (0.0, 0.0), (0.2, 0.0)), desired=np.array([[-50.0, 0.0]]), law="eq9")
    assert out.target_velocity.tolist() == [[0.0, 0.0]]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=1, max_size=4),
       st.tuples(st.floats(-20, 20), st.floats(-20, 20)), st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
       st.sampled_from(["eq23", "eq9", "budget"]))
def test_the_sidestep_never_moves_the_target_toward_the_threats(points, intruder, velocity, law):
    aux = np.array(points, dtype=float)
    if len(aux) > 1 and min(np.hypot(*(aux[i] - aux[j])) for i in range(len(aux)) for j in range(i)) <= GEOMETRY.r_alpha_m:
        aux = aux + 3.0 * GEOMETRY.r_alpha_m * np.arange(len(aux))[:, None]  # Theorem 5.1's premise
    out = _command(aux, _links(list(range(len(aux))), intruder, velocity), desired=np.zeros_like(aux), law=law)
    c_dot_uo = np.sum(out.threat_gradient * out.target_velocity, axis=1)
    assert np.all(c_dot_uo <= 1e-9 * (1.0 + np.hypot(*out.threat_gradient.T)))
    assert np.all(np.hypot(*out.target_velocity.T) <= VEHICLE.desired_speed_m_s + VEHICLE.kappa_o_m_s + 1e-9)


def test_the_sidestep_moves_off_the_line_of_an_intruder_coming_head_on():
    aux = np.array([[0.0, 1.0]])  # just left of the line of an intruder coming from the east
    step = sidestep(aux, _links([0], (100.0, 0.0), (-5.0, 0.0)), np.array([1.5]), np.zeros((1, 2)), np.zeros((1, 2)))
    assert step.active.tolist() == [True]
    assert step.time_to_cpa_s[0] == pytest.approx(20.0)
    assert step.velocity[0, 1] > 1.3  # further left, off the line (within a sixteenth of a turn of square to it)


def test_no_sidestep_once_the_intruder_has_passed_beyond_h_i():
    aux = np.array([[0.0, 0.0]])
    step = sidestep(aux, _links([0], (-OUTER - 1.0, 0.0), (-5.0, 0.0)), np.array([1.5]), np.zeros((1, 2)),
                    np.zeros((1, 2)))
    assert step.active.tolist() == [False]


def test_without_a_velocity_the_sidestep_runs_away_from_an_intruder_within_h_i_bearing_clockwise():
    aux = np.array([[5.0, 0.0]])
    step = sidestep(aux, _links([0], (0.0, 0.0), (0.0, 0.0), known=False), np.array([1.5]), np.zeros((1, 2)),
                    np.zeros((1, 2)))
    assert step.velocity[0, 0] >= 1.5 * math.cos(math.pi / 8) - 1e-12  # away, within a sixteenth of a turn
    assert step.velocity[0, 1] <= 0.0  # and clockwise round it



# --- Theorem 13.1, flown: the auxiliary system alone, against an intruder that pursues -----------


def _pursuit(speed, starts, steps=6000, dt=0.01, bound=VEHICLE.kappa_alpha_m_s):
    """Auxiliaries holding their targets on z^d while an intruder at ``speed`` heads for the nearest
    of them all along (the worst an intruder can do to one): the least distance from an auxiliary
    to it, and between two auxiliaries."""
    aux = np.array(starts, dtype=float)
    n = len(aux)
    target, desired = aux.copy(), aux.copy()
    intruder = np.array([-30.0, 0.0])
    nearest_intruder, nearest_pair = np.inf, np.inf
    for _ in range(steps):
        d = np.hypot(*(aux - intruder).T)
        heading = (aux[np.argmin(d)] - intruder) / d.min()
        velocity = speed * heading
        intr = links(np.arange(n), np.repeat([intruder], n, axis=0), np.repeat([velocity], n, axis=0),
                     np.ones(n, dtype=bool), np.full(n, INNER), np.full(n, OUTER), bound)
        out = _command(aux, intr, target=target, desired=desired)
        target = target + out.target_velocity * dt
        aux = aux + out.aux_velocity * dt
        intruder = intruder + velocity * dt
        nearest_intruder = min(nearest_intruder, float(np.hypot(*(aux - intruder).T).min()))
        if n > 1:
            nearest_pair = min(nearest_pair, min(float(np.hypot(*(aux[i] - aux[j]))) for i in range(n) for j in range(i)))
    return nearest_intruder, nearest_pair


@pytest.mark.slow
@pytest.mark.parametrize("starts", [[(0.0, 0.0)], [(0.0, 0.0), (11.0, 0.0)], [(0.0, 0.0), (11.0, 1.0), (11.0, -11.0)]],
                         ids=["alone", "pushed into a peer", "pushed into two"])
def test_a_pursuing_intruder_at_the_bound_never_reaches_a_i_nor_pushes_two_auxiliaries_within_r_alpha(starts):
    nearest_intruder, nearest_pair = _pursuit(VEHICLE.kappa_alpha_m_s, starts)
    assert nearest_intruder > INNER
    assert nearest_pair > GEOMETRY.r_alpha_m


@pytest.mark.slow
def test_a_pursuing_intruder_beyond_the_bound_in_the_barrier_does_reach_a_i():
    # what the bound rests on: at twice kappa^alpha the same barrier, kept on, gives way
    nearest_intruder, _ = _pursuit(2.0 * VEHICLE.kappa_alpha_m_s, [(0.0, 0.0)], bound=math.inf)
    assert nearest_intruder <= INNER


def test_two_barrier_intruders_within_reach_of_one_auxiliary_raise_the_second_nearest():
    aux = np.array([[0.0, 0.0]])
    both = links(np.zeros(2, dtype=np.intp), np.array([[30.0, 0.0], [-50.0, 0.0]]), np.array([[0.1, 0.0]] * 2),
                 np.ones(2, dtype=bool), np.array([INNER]), np.array([OUTER]), VEHICLE.kappa_alpha_m_s)
    raised = alerts(np.array([0xA, 0xB]), both, None, aux, np.ones(2, dtype=bool), reach_m=GEOMETRY.comm_range_m)
    assert [(a.icao_address, a.reason) for a in raised] == [(0xB, "two_intruders")]
    assert alerts(np.array([0xA, 0xB]), both, None, aux, np.ones(2, dtype=bool), reach_m=0.0) == []
