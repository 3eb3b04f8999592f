"""The standoff heading law (``heading_law = "standoff"``, docs/controller.md section 12): eq. 15
outside r_phi, a guidance angle continuous in the auxiliary's position inside it, its rate
within 6 (relative speed) / r_phi, and Theorem 4.1's r_B = r_phi from the Remark 4.1 start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sim_bridge.batch.motion import unicycle_arc
from swarm_agent.core.control import (
    STANDOFF_INNER,
    _standoff_offset,
    aux_heading,
    initial_aux_position,
    turn_rate,
)
from swarm_agent.core.frames import wrap_pi
from swarm_agent.core.params import HEADING_RATE_FACTOR, ControlGains, VehicleParams

BOUND = HEADING_RATE_FACTOR["standoff"]
angles = st.floats(-math.pi, math.pi)
radii = st.floats(1.0, 500.0)


def _one(x):
    return np.array([x], dtype=float)


def _heading(aircraft, aux, r_phi, law="standoff"):
    return float(aux_heading(np.array([aircraft]), np.array([aux]), _one(r_phi), law)[0])


@given(radii, angles, st.floats(1.0, 5.0))
def test_outside_r_phi_the_standoff_law_is_eq_15(r_phi, theta, beyond):
    aux = (beyond * r_phi * math.cos(theta), beyond * r_phi * math.sin(theta))
    assert abs(wrap_pi(_heading((0.0, 0.0), aux, r_phi) - _heading((0.0, 0.0), aux, r_phi, "eq15"))) < 1e-12


def test_the_offset_runs_from_0_at_r_phi_to_pi_at_a_sixth_of_it_with_zero_slope_at_both_ends():
    r_phi = 60.0
    psi, slope = _standoff_offset(np.array([r_phi, r_phi * STANDOFF_INNER, 2 * r_phi, 1.0, 0.0]), r_phi)
    assert psi.tolist() == pytest.approx([0.0, math.pi, 0.0, math.pi, math.pi])
    assert slope.tolist() == pytest.approx([0.0] * 5, abs=1e-12)
    inside = np.linspace(r_phi * STANDOFF_INNER, r_phi, 1001)
    assert np.all(np.diff(_standoff_offset(inside, r_phi)[0]) < 0)  # pi down to 0 as D grows


def test_halfway_round_the_offset_the_auxiliary_is_off_the_right_wing():
    # psi = pi/2 at D = 7 r_phi / 12: heading theta + pi/2, the auxiliary at theta, a quarter turn clockwise
    r_phi = 12.0
    assert _heading((0.0, 0.0), (7.0, 0.0), r_phi) == pytest.approx(math.pi / 2)


def test_the_field_gradient_reaches_its_bound_at_the_inner_radius_and_nowhere_exceeds_it():
    r_phi = 1.0
    d = np.linspace(STANDOFF_INNER * r_phi, r_phi, 200_001)
    gradient = np.hypot(1.0 / d, _standoff_offset(d, r_phi)[1])  # |grad phi^alpha| = sqrt(1/D^2 + psi'^2)
    assert gradient.max() * r_phi <= BOUND * (1 + 1e-12)
    assert gradient[0] * r_phi == pytest.approx(BOUND)


@settings(max_examples=300)
@given(radii, st.floats(STANDOFF_INNER, 3.0), angles, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_the_guidance_angle_is_continuous_in_the_auxiliary_position(r_phi, share, theta, dx, dy):
    """Lipschitz with the gradient bound 6 / r_phi on the annulus, 1 / D beyond: moving the auxiliary
    by delta turns phi^alpha by at most 6 |delta| / r_phi, wherever the line runs, west of the aircraft too."""
    delta = 1e-3 * r_phi * np.array([dx, dy])
    d = max(share * r_phi, STANDOFF_INNER * r_phi + np.hypot(*delta))  # the move stays outside r_phi / 6
    aux = np.array([d * math.cos(theta), d * math.sin(theta)])
    turned = wrap_pi(_heading((0.0, 0.0), aux + delta, r_phi) - _heading((0.0, 0.0), aux, r_phi))
    assert abs(turned) <= BOUND * np.hypot(*delta) / r_phi * (1 + 1e-6) + 1e-12


def test_across_the_line_due_west_eq_15_jumps_and_the_standoff_law_does_not():
    r_phi = 40.0
    d = r_phi * (1 - 0.5 ** (1 / 3))  # s(D) = 1/2: eq. 15's error jumps by 2 pi (1 - s) = pi
    north, south = (-d, 1e-9), (-d, -1e-9)  # the auxiliary just either side of due west, inside r_phi
    eq15_jump = abs(wrap_pi(_heading((0, 0), north, r_phi, "eq15") - _heading((0, 0), south, r_phi, "eq15")))
    standoff_jump = abs(wrap_pi(_heading((0, 0), north, r_phi) - _heading((0, 0), south, r_phi)))
    assert eq15_jump == pytest.approx(math.pi, abs=1e-6)
    assert standoff_jump < 1e-9


@settings(max_examples=300)
@given(radii, st.floats(STANDOFF_INNER, 1.5), angles, angles, st.floats(0.5, 30.0), st.floats(0.0, 1.0), angles)
def test_the_rate_of_the_guidance_angle_is_within_its_bound(r_phi, share, theta, heading, v, aux_share, aux_dir):
    """|phi^alpha-dot| <= 6 |(x-tilde-dot, y-tilde-dot)| / r_phi wherever D >= r_phi / 6."""
    d = share * r_phi
    u = aux_share * v
    ax, ay, ux, uy = d * math.cos(theta), d * math.sin(theta), u * math.cos(aux_dir), u * math.sin(aux_dir)
    omega = turn_rate(0.0, 0.0, heading, ax, ay, ux, uy, v, r_phi, 0.0, math.inf, True)[1]  # k = 0: the rate alone
    relative = math.hypot(ux - v * math.cos(heading), uy - v * math.sin(heading))
    assert abs(omega) <= BOUND * relative / r_phi * (1 + 1e-9) + 1e-12


@given(radii, st.floats(0.2, 1.5), angles, angles, st.floats(0.5, 30.0), st.floats(0.0, 1.0), angles)
def test_the_rate_is_the_time_derivative_of_the_guidance_angle(r_phi, share, theta, heading, v, aux_share, aux_dir):
    d = share * r_phi
    u = aux_share * v
    ax, ay, ux, uy = d * math.cos(theta), d * math.sin(theta), u * math.cos(aux_dir), u * math.sin(aux_dir)
    rate = turn_rate(0.0, 0.0, heading, ax, ay, ux, uy, v, r_phi, 0.0, math.inf, True)[1]
    h = 1e-6 * r_phi / (v + u)
    vx, vy = v * math.cos(heading), v * math.sin(heading)
    ahead = _heading((vx * h, vy * h), (ax + ux * h, ay + uy * h), r_phi)
    behind = _heading((-vx * h, -vy * h), (ax - ux * h, ay - uy * h), r_phi)
    # psi'' jumps at r_phi and r_phi / 6: there the central difference is only first-order in h
    assert rate == pytest.approx(wrap_pi(ahead - behind) / (2 * h), rel=1e-4, abs=1e-4 * (v + u) / r_phi)


def _gains(n, rng, r_b_share=1.0):
    v = rng.uniform(1.0, 25.0, n)
    vd = v * rng.uniform(0.3, 0.9, n)
    spare = v - vd
    kappa_o, kappa_alpha = spare * rng.uniform(0.1, 0.6, n), None
    kappa_alpha = (v - vd - kappa_o) * rng.uniform(0.1, 1.0, n)
    k = rng.uniform(0.05, 2.0, n)
    v_a = vd + kappa_o + kappa_alpha
    r_phi = rng.uniform(1.0, 3.0, n) * BOUND * (v + v_a) / 1.0  # the budget below with omega-bar - k = 1 to 1/3 rad/s
    omega_bar = k + BOUND * (v + v_a) / r_phi
    return ControlGains.of([VehicleParams(*row) for row in zip(
        v, omega_bar, vd, r_phi, r_b_share * r_phi, kappa_o, kappa_alpha, k, 0.5 * (vd + kappa_o))])


@given(st.integers(0, 2**32 - 1), st.floats(STANDOFF_INNER, 1.0))
def test_remark_4_1_matches_every_initial_heading(seed, r_b_share):
    rng = np.random.default_rng(seed)
    gains = _gains(16, rng, r_b_share)
    heading = rng.uniform(-math.pi, math.pi, 16)
    position = rng.uniform(-1e3, 1e3, (16, 2))
    aux, exact = initial_aux_position(position, heading, gains, "standoff")
    assert exact.all()
    assert np.hypot(*(aux - position).T) == pytest.approx(np.minimum(gains.r_b_m, gains.r_phi_m))
    phi_alpha = aux_heading(position, aux, gains.r_phi_m, "standoff")
    assert np.abs(wrap_pi(phi_alpha - heading)).max() < 1e-9


def _fly_against_an_adversary(gains, rng, heading_law, duration_s=120.0, dt=0.002):
    """The ideal loop of Theorem 4.1 (omega of eq. 14 acted on at once, never saturated) from the
    Remark 4.1 start, each auxiliary at its full speed bound v_a in a direction drawn anew every
    0.5-5 s, half of them receding straight from their aircraft. Returns max and min D / r_phi."""
    n = len(gains.speed_m_s)
    v, r_phi, k = gains.speed_m_s, gains.r_phi_m, gains.k_heading_rad_s
    v_a = gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    x, y, heading = np.zeros(n), np.zeros(n), rng.uniform(-math.pi, math.pi, n)
    aux, _ = initial_aux_position(np.zeros((n, 2)), heading, gains, heading_law)
    ax, ay = aux[:, 0].copy(), aux[:, 1].copy()
    direction, recede, change_at = np.zeros(n), rng.random(n) < 0.5, np.zeros(n)
    largest, smallest = np.zeros(n), np.full(n, np.inf)
    for step in range(round(duration_s / dt)):
        t = step * dt
        renew = t >= change_at
        direction[renew] = rng.uniform(-math.pi, math.pi, int(renew.sum()))
        change_at[renew] = t + rng.uniform(0.5, 5.0, int(renew.sum()))
        rx, ry = ax - x, ay - y
        d = np.hypot(rx, ry)
        largest, smallest = np.maximum(largest, d / r_phi), np.minimum(smallest, d / r_phi)
        ux = np.where(recede, v_a * rx / d, v_a * np.cos(direction))
        uy = np.where(recede, v_a * ry / d, v_a * np.sin(direction))
        omega = turn_rate(x, y, heading, ax, ay, ux, uy, v, r_phi, k, np.inf, heading_law == "standoff")[0]
        x, y, heading = unicycle_arc(x, y, heading, v, omega, dt)
        ax, ay = ax + ux * dt, ay + uy * dt
    return largest, smallest


@pytest.mark.slow
def test_theorem_4_1_holds_at_r_b_equal_r_phi_from_the_remark_4_1_start():
    """The bound could be refuted here: eq. 15 under the same adversary leaves r_phi."""
    gains = _gains(64, np.random.default_rng(1))
    largest, smallest = _fly_against_an_adversary(gains, np.random.default_rng(2), "standoff")
    assert largest.max() <= 1.0 + 1e-3
    assert smallest.min() >= STANDOFF_INNER * (1.0 - 1e-3)
    eq15_largest, _ = _fly_against_an_adversary(gains, np.random.default_rng(2), "eq15")
    assert eq15_largest.max() > 1.01


def test_an_unknown_heading_law_is_refused():
    from swarm_agent.core.control import heading_command
    gains = _gains(1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="heading_law must be one of"):
        heading_command(np.zeros((1, 2)), np.zeros(1), np.ones((1, 2)), np.zeros((1, 2)), gains, heading_law="eq16")
