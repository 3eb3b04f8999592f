"""Margins by design (``swarm_agent/core/margins.py``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario
import numpy as np

from sim_bridge.batch.motion import lagged_arcs, unicycle_arc
from swarm_agent.core.control import turn_rate
from swarm_agent.core.design import AircraftLimits, design_swarm
from swarm_agent.core.margins import TERMS, Conditions, MarginSettings, check_margins, heading_recovery_m, held_error_rad, margins
from swarm_agent.core.params import ControlGains
from tests.conftest import CONFIG

PAPER8 = load_scenario(CONFIG / "paper8.toml")
BOT = design_swarm([AircraftLimits("bot", 2.0, 15.0)], safe_distance_m=10.0, comm_range_m=400.0)
BOT_GAINS = ControlGains.of(list(BOT.vehicle_types.values()))
conditions = st.builds(Conditions, st.floats(0.001, 0.2), st.floats(0.0, 0.5), st.floats(0.0, 0.5), st.floats(0.0, 1.0))


def _reach(gains):
    """r_phi + G: Theorem 4.1's bound with the heading error eq. 15's branch cut can leave r_phi with."""
    v_a = gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    return gains.r_phi_m + heading_recovery_m(gains.speed_m_s, v_a, gains.k_heading_rad_s)


def test_with_the_paper_s_model_only_the_heading_recovery_is_added():
    gains = PAPER8.gains()
    m = margins(PAPER8.geometry, gains, Conditions(0.0))
    assert m.terms_m == {"heading_recovery": pytest.approx(float(np.max(_reach(gains) - gains.r_b_m))),
                         **{name: 0.0 for name in TERMS[1:]}}
    assert m.r_b_m == pytest.approx(tuple(np.maximum(gains.r_b_m, _reach(gains))))


@given(conditions)
def test_each_term_is_its_formula(c):
    gains = PAPER8.gains()
    v, v_a = gains.speed_m_s, gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    m = margins(PAPER8.geometry, gains, c)
    assert m.terms_m["control_period"] == pytest.approx(float(((v + v_a) * c.control_period_s).max()))
    assert m.terms_m["turn_response"] == pytest.approx(float(((v + v_a) * (c.turn_lag_s + c.turn_delay_s)).max()))
    assert m.terms_m["aux_step"] == pytest.approx(2 * float(v_a.max()) * c.control_period_s)
    assert m.terms_m["peer_age"] == pytest.approx(float(v_a.max()) * c.peer_age_s)


@given(conditions)
def test_the_inflated_radii_keep_theorem_5_1_with_the_inflated_r_b(c):
    m = margins(PAPER8.geometry, PAPER8.gains(), c)
    g, widest = m.geometry, max(m.r_b_m)
    assert g.r_alpha_m >= g.safe_distance_m + 2 * widest + m.terms_m["aux_step"] + m.terms_m["peer_age"] - 1e-12
    assert g.R_alpha_m <= g.comm_range_m - 2 * widest - m.terms_m["peer_age"] + 1e-12
    assert g.r_alpha_m >= PAPER8.geometry.r_alpha_m and g.R_alpha_m <= PAPER8.geometry.R_alpha_m
    if not check_margins(m):
        assert g.r_alpha_m < g.h_alpha_m < g.R_alpha_m


def test_margins_that_leave_no_band_are_refused_naming_every_term():
    m = margins(BOT.geometry, BOT_GAINS, Conditions(0.05, 0.3, 0.3, 20.0))
    problems = check_margins(m)
    assert [p.rule for p in problems] == ["margin_room"]
    assert all(name in problems[0].message for name in TERMS)


def test_an_auxiliary_as_fast_as_its_aircraft_with_a_late_loop_has_no_bound():
    # Table I's fast type: v_a = v, so e* = 0 and any heading error held lets the auxiliary outrun it
    m = margins(PAPER8.geometry, PAPER8.gains(), Conditions(0.05))
    assert math.isinf(m.terms_m["heading_recovery"])
    assert "margin_heading" in [p.rule for p in check_margins(m)]
    # with the paper's instant loop no error is held and G is finite (the integrand vanishes as e^2)
    ideal = margins(PAPER8.geometry, PAPER8.gains(), Conditions(0.0))
    assert math.isfinite(ideal.terms_m["heading_recovery"])
    assert "margin_heading" not in [p.rule for p in check_margins(ideal)]


def test_a_loop_acting_later_than_1_over_e_k_has_no_bound():
    k = float(BOT_GAINS.k_heading_rad_s.max())
    rules = [p.rule for p in check_margins(margins(BOT.geometry, BOT_GAINS, Conditions(0.05, 1.0 / k, 0.0)))]
    assert "margin_heading_loop" in rules
    assert check_margins(margins(BOT.geometry, BOT_GAINS, Conditions(0.05, 0.3, 0.3, 0.65))) == []


def test_the_peer_age_covers_the_lost_states_but_never_beyond_the_oldest_state_used():
    s = MarginSettings(apply=True, lost_states=2)
    assert s.peer_age_s(0.05, 0.1, 1.0) == pytest.approx(0.1 + 3 * 0.05)
    assert s.peer_age_s(0.05, 0.9, 1.0) == 1.0


@pytest.mark.parametrize("field, value", [("apply", "yes"), ("lost_states", -1)])
def test_a_bad_margins_table_names_the_field(field, value):
    with pytest.raises(ConfigError, match=f"margins.{field}"):
        MarginSettings.from_dict({field: value})


def test_the_control_period_term_is_the_distance_both_cover_in_one_period():
    # bot: v = 2, v_a = 1.6 + 0.2 + 0.16 = 1.96 m/s; at 20 Hz 0.198 m
    m = margins(BOT.geometry, BOT_GAINS, Conditions(0.05))
    assert m.terms_m["control_period"] == pytest.approx(0.198)
    held = held_error_rad(2.0, 1.96, BOT_GAINS.r_phi_m, 0.05)
    reach = BOT_GAINS.r_phi_m + heading_recovery_m(2.0, 1.96, BOT_GAINS.k_heading_rad_s, math.pi, held)
    assert m.r_b_m == pytest.approx(tuple(reach + 0.198))
    assert math.isclose(m.geometry.r_alpha_m, 10.0 + 2 * max(m.r_b_m) + 2 * 1.96 * 0.05)


def test_the_heading_recovery_of_table_i_types_and_of_a_designed_vehicle():
    # eq. 14's error decays from pi at k e / (1 + |e|) while the auxiliary recedes at v_a
    assert heading_recovery_m(2.0, 2.0, 4.85) == pytest.approx(1.975, abs=1e-3)  # Table I fast: v_a = v
    assert heading_recovery_m(2.0, 1.96, 0.2628) == pytest.approx(35.50, abs=0.01)  # bot: 2 m/s, 15 deg bank
    assert heading_recovery_m(2.0, 1.96, 0.2628, error_rad=0.1) == 0.0  # below e*: it already closes


def _fly_away_from_a_receding_auxiliary(v, v_a, k, e0, r_phi, dt, period_s, delay_s=0.0, lag_s=0.0, duration_s=80.0):
    """The worst case of heading_recovery_m: an aircraft at D = r_phi flying e0 off the line to its
    auxiliary, which recedes along that line at v_a throughout; eq. 14-17 (turn_rate) computed every
    ``period_s``, acted on ``delay_s`` later through a first-order lag ``lag_s``. How far D goes past r_phi
    before the aircraft is back within it (inside, eq. 15 no longer points at the auxiliary: a new start)."""
    n = len(v)
    x, y, heading, flown = np.zeros(n), np.zeros(n), e0.copy(), np.zeros(n)
    ax, ay = r_phi.copy(), np.zeros(n)  # due east: e = -e0
    every, pending, command, grown = round(period_s / dt), [np.zeros(n)] * round(delay_s / dt), np.zeros(n), np.zeros(n)
    back = np.zeros(n, dtype=bool)
    for step in range(round(duration_s / dt)):
        rx, ry = ax - x, ay - y
        d = np.hypot(rx, ry)
        back |= (grown > 0) & (d < r_phi)
        grown = np.where(back, grown, np.maximum(grown, d - r_phi))
        ux, uy = v_a * rx / d, v_a * ry / d
        if step % every == 0:
            command = turn_rate(x, y, heading, ax, ay, ux, uy, v, r_phi, k, np.inf, False)[0]
        pending.append(command)
        acted = pending.pop(0)
        if lag_s:
            x, y, heading, flown = lagged_arcs(x, y, heading, flown, acted, v, dt, lag_s, 1)
        else:
            x, y, heading = unicycle_arc(x, y, heading, v, acted, dt)
        ax, ay = ax + ux * dt, ay + uy * dt
    return grown


def _worst_cases(n, seed, delay_s):
    rng = np.random.default_rng(seed)
    v = rng.uniform(1.0, 25.0, n)
    v_a = v * rng.uniform(0.6, 0.999, n)
    k = rng.uniform(0.2, 3.0, n)
    if delay_s:
        k = np.minimum(k, np.exp(-1.0) / delay_s)  # the delayed loop's damping condition (heading_loop)
    e0 = np.minimum(np.pi - 1e-3, np.arccos(v_a / v) + rng.uniform(0.1, np.pi, n))
    return v, v_a, k, e0, rng.uniform(5.0, 200.0, n)


@pytest.mark.slow
def test_the_heading_recovery_is_what_the_worst_manoeuvre_gains_beyond_r_phi():
    v, v_a, k, e0, r_phi = _worst_cases(48, 0, 0.0)
    bound = heading_recovery_m(v, v_a, k, e0)
    grown = _fly_away_from_a_receding_auxiliary(v, v_a, k, e0, r_phi, 0.002, 0.002)
    assert np.all(grown <= bound * (1 + 1e-3)) and np.all(grown >= 0.99 * bound)


@pytest.mark.parametrize("period_s, delay_s, lag_s", [(0.05, 0.0, 0.0), (0.05, 0.3, 0.3), (0.1, 0.5, 0.2)])
def test_with_a_held_late_lagging_turn_the_worst_manoeuvre_stays_within_r_b_prime(period_s, delay_s, lag_s):
    late = period_s + delay_s + lag_s
    v, v_a, k, e0, r_phi = _worst_cases(32, 1, late)
    bound = heading_recovery_m(v, v_a, k, e0, held_error_rad(v, v_a, r_phi, late)) + (v + v_a) * late
    grown = _fly_away_from_a_receding_auxiliary(v, v_a, k, e0, r_phi, 0.002, period_s, delay_s, lag_s)
    assert np.isfinite(bound).sum() >= 16 and np.all(grown <= bound)


@given(conditions)
def test_under_the_standoff_law_r_b_prime_is_r_phi_plus_the_control_period_and_turn_response(c):
    m = margins(BOT.geometry, BOT_GAINS, c, "standoff")
    assert m.terms_m["heading_recovery"] == 0.0  # BOT has r_B = r_phi: no branch cut to recover from
    late = m.terms_m["control_period"] + m.terms_m["turn_response"]
    assert m.r_b_m == pytest.approx(tuple(BOT_GAINS.r_phi_m + late))


def test_the_standoff_law_keeps_the_conditions_of_a_late_loop():
    # k (T + tau + d) <= 1/e and e_h < e* bound the decay outside r_phi under either law
    m = margins(BOT.geometry, BOT_GAINS, Conditions(0.05, 0.3, 3.0, 0.0), "standoff")
    assert {p.rule for p in check_margins(m)} >= {"margin_heading_loop", "margin_heading"}
