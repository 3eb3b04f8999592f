"""The controller's math (docs/controller.md, sections 2-5) as properties."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm_agent.core import control
from swarm_agent.core.params import ControlGains, SwarmGeometry, VehicleParams

PAPER_SLOW = VehicleParams(1.5, math.pi, 1.0, 10.0, 6.75, 0.35, 0.15, 2.39, 0.02)
PAPER_FAST = VehicleParams(2.0, 2 * math.pi, 1.81, 8.0, 7.57, 0.13, 0.06, 4.85, 0.02)
GEOMETRY = SwarmGeometry(40.0, 4.0, 19.14, 24.86, 22.0, 0.1)

coord = st.floats(-200.0, 200.0, allow_nan=False)
point = st.tuples(coord, coord).map(np.array)
angle = st.floats(-10.0, 10.0, allow_nan=False)


def gains_of(*vehicles):
    return ControlGains.of(list(vehicles))


# --- Potentials --------------------------------------------------------------------------


@given(st.floats(1.0, 10.0), st.floats(1.01, 3.0), st.floats(0.0, 1.0), st.floats(0, 2 * math.pi))
def test_avoidance_gradient_matches_finite_differences(a, b_over_a, frac, direction):
    b = a * b_over_a
    d = a + (b - a) * (0.02 + 0.96 * frac)  # strictly inside (a, b), away from the pole
    v = np.array([d * math.cos(direction), d * math.sin(direction)])
    w = np.zeros(2)
    grad = control.avoidance_gradient(v, w, a, b)
    h = 1e-6 * d
    numeric = np.array([
        (control.avoidance(v + h * e, w, a, b) - control.avoidance(v - h * e, w, a, b)) / (2 * h)
        for e in np.eye(2)
    ])
    assert np.allclose(grad, numeric, rtol=1e-4, atol=1e-8 * max(1.0, np.abs(numeric).max()))


@given(point, point, st.floats(1.0, 10.0), st.floats(1.01, 3.0))
def test_avoidance_is_symmetric_and_its_gradient_antisymmetric(v, w, a, ratio):
    b = a * ratio
    assert control.avoidance(v, w, a, b) == pytest.approx(control.avoidance(w, v, a, b))
    assert np.allclose(control.avoidance_gradient(v, w, a, b), -control.avoidance_gradient(w, v, a, b))


@given(point, st.floats(0.0, 1.0), st.floats(0, 2 * math.pi))
def test_avoidance_gradient_points_toward_the_other_point(w, frac, direction):
    a, b = 19.14, 22.0
    d = a + (b - a) * (0.01 + 0.98 * frac)
    v = w + d * np.array([math.cos(direction), math.sin(direction)])
    grad = control.avoidance_gradient(v, w, a, b)
    assert np.dot(grad, w - v) > 0


@given(st.floats(22.0, 1000.0))
def test_avoidance_is_zero_beyond_b(d):
    v, w = np.array([d, 0.0]), np.zeros(2)
    assert control.avoidance(v, w, 19.14, 22.0) == 0.0
    assert np.all(control.avoidance_gradient(v, w, 19.14, 22.0) == 0.0)


def test_avoidance_grows_without_bound_toward_a():
    values = [control.avoidance(np.array([19.14 + eps, 0.0]), np.zeros(2), 19.14, 22.0) for eps in (1e-1, 1e-3, 1e-5)]
    assert values[0] < values[1] < values[2] and values[2] > 1e6


@given(st.floats(0.0, 19.14))
def test_repulsion_stays_on_inside_the_avoidance_radius(d):
    # Section 2's formula is 0 inside a; the implementation keeps the maximal push instead.
    v, w = np.array([d, 0.0]), np.zeros(2)
    assume(d > 1e-6)
    grad = control.avoidance_gradient(v, w, 19.14, 22.0)
    assert grad[0] < 0 and control.avoidance(v, w, 19.14, 22.0) > 1e6


def test_sigma_h_is_the_avoidance_value_at_h_alpha():
    g = GEOMETRY
    at_h = control.avoidance(np.array([g.h_alpha_m, 0.0]), np.zeros(2), g.r_alpha_m, g.R_alpha_m)
    assert control.sigma_h(g) == pytest.approx(at_h)


# --- Auxiliary system --------------------------------------------------------------------


def _unit(theta):
    return np.array([math.cos(theta), math.sin(theta)])


def _aux(law, n_neighbours, data, vehicle=PAPER_FAST):
    own = data.draw(point)
    neighbours = np.array([data.draw(point) for _ in range(n_neighbours)]).reshape(-1, 2)
    gains = gains_of(vehicle)
    cmd = control.auxiliary_command(
        target=data.draw(point)[None], aux_position=own[None],
        desired_position=data.draw(point)[None],
        desired_velocity=_unit(data.draw(angle))[None] * vehicle.desired_speed_m_s,
        receiver=np.zeros(n_neighbours, dtype=int), neighbour_aux=neighbours,
        gains=gains, geometry=GEOMETRY, law=law,
    )
    return cmd, own, neighbours


@settings(max_examples=300)
@given(st.sampled_from(control.TRACKING_LAWS), st.integers(0, 6), st.sampled_from([PAPER_SLOW, PAPER_FAST]), st.data())
def test_auxiliary_never_outruns_its_aircraft(law, k, vehicle, data):
    cmd, _, _ = _aux(law, k, data, vehicle)
    speed = np.hypot(*cmd.aux_velocity[0])
    assert speed <= vehicle.speed_m_s + 1e-9
    assert speed <= vehicle.desired_speed_m_s + vehicle.kappa_o_m_s + vehicle.kappa_alpha_m_s + 1e-9


@given(st.sampled_from(["eq23", "budget"]), st.integers(1, 6), st.data())
def test_target_never_moves_toward_the_threats(law, k, data):
    cmd, _, _ = _aux(law, k, data)
    u, c = cmd.target_velocity[0], cmd.threat_gradient[0]
    assert np.dot(u, c) <= 1e-9 * np.linalg.norm(u) * np.linalg.norm(c)


def test_eq23_rotates_clockwise_around_a_threat_ahead():
    # Threat due north, tracking wants to go north: z^o turns to c rotated +90 deg = west,
    # i.e. the pair turns clockwise about its midpoint.
    gains = gains_of(PAPER_SLOW)
    cmd = control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([[0.0, 100.0]]), desired_velocity=np.array([[0.0, 1.0]]),
        receiver=np.array([0]), neighbour_aux=np.array([[0.0, 20.0]]),
        gains=gains, geometry=GEOMETRY,
    )
    assert cmd.avoiding[0]
    assert np.allclose(cmd.target_velocity[0], [-PAPER_SLOW.gamma_m_s, 0.0])


def test_eq23_keeps_tracking_away_from_a_threat_behind():
    gains = gains_of(PAPER_SLOW)
    cmd = control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([[0.0, 100.0]]), desired_velocity=np.array([[0.0, 1.0]]),
        receiver=np.array([0]), neighbour_aux=np.array([[0.0, -20.0]]),
        gains=gains, geometry=GEOMETRY,
    )
    assert not cmd.avoiding[0]
    assert cmd.target_velocity[0, 1] > 1.0


def _one_threat(law, desired_velocity, threat=(0.0, 20.0), vehicle=PAPER_SLOW, desired_position=(0.0, 100.0)):
    return control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([desired_position]), desired_velocity=np.array([desired_velocity]),
        receiver=np.array([0]), neighbour_aux=np.array([threat]),
        gains=gains_of(vehicle), geometry=GEOMETRY, law=law,
    )


def test_budget_rotates_at_gamma_when_the_track_leads_straight_at_the_threat():
    cmd = _one_threat("budget", [0.0, 1.0])
    assert cmd.avoiding[0]
    assert np.allclose(cmd.target_velocity[0], [-PAPER_SLOW.gamma_m_s, 0.0])


def test_budget_keeps_the_tracks_component_along_the_rotation():
    # threat due north, track north-west at full speed: eq. 23 would creep west at gamma; the
    # budget law keeps the candidate's westward component, and nothing toward the threat
    v = PAPER_SLOW.desired_speed_m_s / math.sqrt(2)
    cmd = _one_threat("budget", [-v, v], desired_position=(-100.0, 100.0))
    track_x = -v - PAPER_SLOW.kappa_o_m_s * 100.0 / (math.sqrt(2) * 100.0 + 0.1)
    assert cmd.avoiding[0]
    assert np.allclose(cmd.target_velocity[0], [track_x, 0.0])


def test_budget_moves_the_roundabouts_way_when_the_track_leads_the_other_way():
    cmd = _one_threat("budget", [1.0, 1.0], desired_position=(100.0, 100.0))
    assert np.allclose(cmd.target_velocity[0], [-PAPER_SLOW.gamma_m_s, 0.0])


@given(st.floats(0.05, 1.5))
def test_budget_is_continuous_across_the_switching_surface(along):
    # a track tangent to the threat's level set, nudged to either side of it: eq. 23 switches
    # between tracking and a rotation at gamma there, the budget law gives the same u^o either way
    sides = [_one_threat("budget", [-along, nudge], desired_position=(-1e3, 0.0)) for nudge in (-1e-9, 1e-9)]
    assert [bool(cmd.avoiding[0]) for cmd in sides] == [False, True]
    assert np.allclose(sides[0].target_velocity, sides[1].target_velocity, atol=1e-8)


@given(st.floats(0.0, 1.0), st.floats(0, 2 * math.pi))
def test_budget_closes_on_its_desired_point_with_the_speed_its_track_leaves_unused(fraction, direction):
    track_speed = fraction * PAPER_SLOW.desired_speed_m_s
    cmd = control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=(1e6 * _unit(direction))[None], desired_velocity=(track_speed * _unit(direction))[None],
        receiver=np.zeros(0, dtype=int), neighbour_aux=np.zeros((0, 2)),
        gains=gains_of(PAPER_SLOW), geometry=GEOMETRY, law="budget",
    )
    bound = PAPER_SLOW.desired_speed_m_s + PAPER_SLOW.kappa_o_m_s
    assert np.hypot(*cmd.target_velocity[0]) == pytest.approx(bound)


def test_budget_closes_at_kappa_o_on_a_track_at_full_speed():
    v = PAPER_SLOW.desired_speed_m_s
    laws = [control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([[0.0, 50.0]]), desired_velocity=np.array([[v, 0.0]]),
        receiver=np.zeros(0, dtype=int), neighbour_aux=np.zeros((0, 2)),
        gains=gains_of(PAPER_SLOW), geometry=GEOMETRY, law=law,
    ) for law in ("eq23", "budget")]
    assert np.array_equal(laws[0].target_velocity, laws[1].target_velocity)


def _bound_gamma(vehicle):
    return replace(vehicle, gamma_m_s=vehicle.desired_speed_m_s + vehicle.kappa_o_m_s)


def _grazing(law, threat_distance, desired_position=(1e3, 1.0), desired_velocity=(1.0, 0.0)):
    # threat due north, candidate east and a hair north of it: it grazes the threat on the side
    # that eq. 23's rotation, west, turns away from
    return _one_threat(law, list(desired_velocity), threat=(0.0, threat_distance), vehicle=_bound_gamma(PAPER_SLOW),
                       desired_position=desired_position)


def test_budget_turns_the_way_a_grazing_candidate_leads_round_a_weak_threat():
    gamma = PAPER_SLOW.desired_speed_m_s + PAPER_SLOW.kappa_o_m_s
    budget, eq23 = _grazing("budget", 21.9), _grazing("eq23", 21.9)
    assert budget.avoiding[0] and eq23.avoiding[0]
    assert np.allclose(eq23.target_velocity[0], [-gamma, 0.0])  # the long way round, back along the track
    assert np.allclose(budget.target_velocity[0], [gamma, 0.0])  # on along it, still not toward the threat


def test_budget_keeps_eq23s_way_round_a_near_threat():
    gamma = PAPER_SLOW.desired_speed_m_s + PAPER_SLOW.kappa_o_m_s
    near = GEOMETRY.h_alpha_m - 0.5 * (GEOMETRY.h_alpha_m - GEOMETRY.r_alpha_m)
    assert np.allclose(_grazing("budget", near).target_velocity[0], [-gamma, 0.0])


def test_budget_keeps_eq23s_way_where_the_desired_point_lies_the_other_way():
    # the candidate leads east only because its track's velocity does; the desired point is west
    gamma = PAPER_SLOW.desired_speed_m_s + PAPER_SLOW.kappa_o_m_s
    cmd = _grazing("budget", 21.9, desired_position=(-1e3, 1.0), desired_velocity=(1.0, 0.0))
    assert cmd.avoiding[0]
    assert np.allclose(cmd.target_velocity[0], [-gamma, 0.0])


def test_the_other_way_gradient_is_one_neighbours_at_its_depth():
    g = GEOMETRY
    d = g.h_alpha_m - control.OTHER_WAY_DEPTH * (g.h_alpha_m - g.r_alpha_m)
    grad = control.avoidance_gradient(np.array([d, 0.0]), np.zeros(2), g.r_alpha_m, g.h_alpha_m)
    assert control.other_way_gradient(g) == pytest.approx(np.hypot(*grad))


speed = st.floats(0.0, 50.0)
heading = st.floats(-math.pi, math.pi)


@settings(max_examples=500)
@given(speed, heading, st.floats(-12.0, 6.0), heading, st.floats(0.0, 1e4), heading, st.floats(0.0, 60.0),
       st.floats(-9.0, 3.0))
def test_budget_rotation_keeps_theorem_61s_two_conditions(track_speed, track_dir, log_c, c_dir, toward_m, toward_dir,
                                                          gamma, log_below):
    # c . u^o <= 0 and |u^o| <= max(gamma, |candidate|) <= v^d + kappa^o, whichever way it turns
    track, c, toward = track_speed * _unit(track_dir), 10.0**log_c * _unit(c_dir), toward_m * _unit(toward_dir)
    ux, uy, avoiding = control.rotated_tracking(track[0], track[1], c[0], c[1], gamma, "budget",
                                                toward[0], toward[1], 10.0**log_below)
    u = np.array([ux, uy])
    assert np.dot(u, c) <= (1e-9 * np.linalg.norm(u) + 1e-15) * np.linalg.norm(c)
    assert np.linalg.norm(u) <= max(gamma, track_speed) * (1.0 + 1e-12) + 1e-12
    if avoiding:  # along the threats' level set, never off it toward them
        assert abs(np.dot(u, c)) <= (1e-9 * np.linalg.norm(u) + 1e-15) * np.linalg.norm(c)


@settings(max_examples=300)
@given(st.integers(1, 4), st.sampled_from([PAPER_SLOW, PAPER_FAST]), st.data())
def test_budget_target_keeps_both_conditions_among_weak_threats(k, vehicle, data):
    # neighbours in the shallow band, where the rotation may turn the other way
    g, vehicle = GEOMETRY, _bound_gamma(vehicle)
    own = data.draw(point)
    band = st.floats(g.h_alpha_m - control.OTHER_WAY_DEPTH * (g.h_alpha_m - g.r_alpha_m), g.h_alpha_m)
    neighbours = np.array([own + data.draw(band) * _unit(data.draw(heading)) for _ in range(k)])
    cmd = control.auxiliary_command(
        target=data.draw(point)[None], aux_position=own[None], desired_position=data.draw(point)[None],
        desired_velocity=_unit(data.draw(angle))[None] * vehicle.desired_speed_m_s * data.draw(st.floats(0.0, 1.0)),
        receiver=np.zeros(k, dtype=int), neighbour_aux=neighbours, gains=gains_of(vehicle), geometry=g, law="budget",
    )
    u, c = cmd.target_velocity[0], cmd.threat_gradient[0]
    assert np.dot(u, c) <= 1e-9 * np.linalg.norm(u) * np.linalg.norm(c)
    assert np.linalg.norm(u) <= (vehicle.desired_speed_m_s + vehicle.kappa_o_m_s) * (1.0 + 1e-12)
    assert np.linalg.norm(cmd.aux_velocity[0]) <= vehicle.speed_m_s + 1e-9


def test_eq9_stops_tracking_inside_h_alpha():
    gains = gains_of(PAPER_SLOW)
    cmd = control.auxiliary_command(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([[0.0, 100.0]]), desired_velocity=np.array([[0.0, 1.0]]),
        receiver=np.array([0]), neighbour_aux=np.array([[GEOMETRY.h_alpha_m - 0.5, 0.0]]),
        gains=gains, geometry=GEOMETRY, law="eq9",
    )
    assert np.all(cmd.target_velocity == 0.0)


@given(st.floats(24.86, 40.0))
def test_eq9_tracks_at_full_speed_with_no_neighbour_inside_R_alpha(d):
    gains = gains_of(PAPER_SLOW)
    args = dict(
        target=np.zeros((1, 2)), aux_position=np.zeros((1, 2)),
        desired_position=np.array([[0.0, 100.0]]), desired_velocity=np.array([[0.0, 1.0]]),
        gains=gains, geometry=GEOMETRY, law="eq9",
    )
    alone = control.auxiliary_command(receiver=np.zeros(0, int), neighbour_aux=np.zeros((0, 2)), **args)
    with_far = control.auxiliary_command(receiver=np.array([0]), neighbour_aux=np.array([[d, 0.0]]), **args)
    assert np.allclose(alone.target_velocity, with_far.target_velocity)


def test_vectorised_rows_equal_one_row_at_a_time():
    rng = np.random.default_rng(7)
    n = 6
    vehicles = [PAPER_SLOW if k % 2 else PAPER_FAST for k in range(n)]
    gains = gains_of(*vehicles)
    aux = rng.uniform(-30, 30, (n, 2))
    pos = aux + rng.uniform(-5, 5, (n, 2))
    heading = rng.uniform(-math.pi, math.pi, n)
    target = aux + rng.uniform(-3, 3, (n, 2))
    desired = rng.uniform(-100, 100, (n, 2))
    desired_dot = rng.uniform(-0.7, 0.7, (n, 2))
    recv, send = np.nonzero(~np.eye(n, dtype=bool))
    batch = control.control_step(pos, heading, target, aux, desired, desired_dot, recv, aux[send], gains, GEOMETRY)
    for i in range(n):
        others = aux[np.arange(n) != i]
        single = control.control_step(
            pos[i:i + 1], heading[i:i + 1], target[i:i + 1], aux[i:i + 1], desired[i:i + 1],
            desired_dot[i:i + 1], np.zeros(n - 1, int), others, gains.take([i]), GEOMETRY,
        )
        assert np.allclose(single.turn_rate_rad_s, batch.turn_rate_rad_s[i])
        assert np.allclose(single.aux_velocity, batch.aux_velocity[i])


def test_heterogeneous_rows_use_their_own_parameters():
    gains = gains_of(PAPER_SLOW, PAPER_FAST)
    args = dict(
        target=np.array([[0.0, 0.0], [500.0, 0.0]]), aux_position=np.array([[0.0, 0.0], [500.0, 0.0]]),
        desired_position=np.array([[0.0, 100.0], [500.0, 100.0]]),
        desired_velocity=np.zeros((2, 2)), receiver=np.zeros(0, int), neighbour_aux=np.zeros((0, 2)),
        gains=gains, geometry=GEOMETRY,
    )
    cmd = control.auxiliary_command(**args)
    speeds = np.hypot(*cmd.target_velocity.T)
    assert speeds == pytest.approx([0.35 * 100 / 100.1, 0.13 * 100 / 100.1])


# --- Heading control ---------------------------------------------------------------------


@settings(max_examples=300)
@given(point, angle, st.tuples(st.floats(-30, 30), st.floats(-30, 30)).map(np.array), st.tuples(st.floats(-2, 2), st.floats(-2, 2)).map(np.array), st.sampled_from([PAPER_SLOW, PAPER_FAST]))
def test_turn_rate_never_exceeds_its_limit(pos, heading, offset, aux_vel, vehicle):
    gains = gains_of(vehicle)
    cmd = control.heading_command(pos[None], np.array([heading]), (pos + offset)[None], aux_vel[None], gains)
    assert abs(cmd.turn_rate_rad_s[0]) <= vehicle.turn_rate_limit_rad_s
    assert np.isfinite(cmd.turn_rate_rad_s[0])


@given(st.floats(-math.pi + 0.01, math.pi - 0.01), st.floats(0.5, 1.0))
def test_aux_heading_is_theta_outside_r_phi_and_shrunk_inside(theta, frac):
    gains = gains_of(PAPER_SLOW)
    direction = np.array([math.cos(theta), math.sin(theta)])
    far = control.aux_heading(np.zeros((1, 2)), (15.0 * direction)[None], gains.r_phi_m)
    near = control.aux_heading(np.zeros((1, 2)), (10.0 * frac * direction)[None], gains.r_phi_m)
    assert far[0] == pytest.approx(theta)
    assert abs(near[0]) <= abs(theta) + 1e-12


def test_positive_heading_error_turns_counter_clockwise():
    gains = gains_of(PAPER_SLOW)
    # Aircraft heading east, auxiliary ahead-left (north-east) and standing still.
    cmd = control.heading_command(np.zeros((1, 2)), np.array([0.0]), np.array([[12.0, 12.0]]), np.zeros((1, 2)), gains)
    assert cmd.heading_error_rad[0] > 0 and cmd.turn_rate_rad_s[0] > 0


@given(st.floats(0.2, 9.8), st.floats(-3.0, 3.0), angle, st.tuples(st.floats(-1, 1), st.floats(-1, 1)).map(np.array),
       st.one_of(st.none(), st.floats(0.2, 3.0)))
def test_aux_heading_rate_is_the_time_derivative_of_aux_heading(distance, theta, heading, aux_vel, ground_speed):
    """At the paper's constant speed, or at the ground speed an aircraft has in wind."""
    gains = gains_of(PAPER_SLOW)
    pos = np.zeros((1, 2))
    aux = (distance * np.array([math.cos(theta), math.sin(theta)]))[None]
    phi = np.array([heading])
    speed = None if ground_speed is None else np.array([ground_speed])
    cmd = control.heading_command(pos, phi, aux, aux_vel[None], gains, speed)
    rate = cmd.unsaturated_turn_rate_rad_s[0] - gains.k_heading_rad_s[0] * cmd.heading_error_rad[0] / (1 + abs(cmd.heading_error_rad[0]))
    h = 1e-6
    moving = gains.speed_m_s[0] if ground_speed is None else ground_speed
    vel = moving * np.array([[math.cos(heading), math.sin(heading)]])
    ahead = control.aux_heading(pos + vel * h, aux + aux_vel * h, gains.r_phi_m)
    behind = control.aux_heading(pos - vel * h, aux - aux_vel * h, gains.r_phi_m)
    assume(abs(ahead[0] - behind[0]) < 1.0)  # not across the theta = +-pi cut
    assert rate == pytest.approx((ahead[0] - behind[0]) / (2 * h), rel=1e-4, abs=1e-6)


# --- Initialisation ----------------------------------------------------------------------


@given(st.floats(-2.9, 2.9), point, st.sampled_from([PAPER_SLOW, PAPER_FAST]))
def test_initial_aux_gives_zero_heading_error(phi0, pos, vehicle):
    gains = gains_of(vehicle)
    aux, exact = control.initial_aux_position(pos[None], np.array([phi0]), gains)
    assert exact[0]
    assert float(control.aux_heading(pos[None], aux, gains.r_phi_m)[0]) == pytest.approx(phi0, abs=1e-9)
    assert np.hypot(*(aux[0] - pos)) == pytest.approx(min(vehicle.r_b_m, vehicle.r_phi_m))


def test_initial_aux_reports_an_unreachable_heading():
    gains = gains_of(PAPER_SLOW)  # s(6.75) = 0.966: |phi0| above 0.966 pi is out of reach
    _, exact = control.initial_aux_position(np.zeros((1, 2)), np.array([3.1]), gains)
    assert not exact[0]


def test_unknown_law_is_refused():
    with pytest.raises(ValueError, match="law"):
        control.auxiliary_command(
            np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)),
            np.zeros(0, int), np.zeros((0, 2)), gains_of(PAPER_SLOW), GEOMETRY, law="eq99",
        )


def test_auxiliary_states_advance_by_one_forward_euler_step():
    out = control.ControlOutput(np.zeros(1), np.array([[1.0, -2.0]]), np.array([[0.5, 0.25]]), np.zeros(1, bool), None)
    target, aux = control.advance_auxiliary(np.array([[10.0, 20.0]]), np.array([[3.0, 4.0]]), out, 0.1)
    np.testing.assert_allclose(target, [[10.1, 19.8]])
    np.testing.assert_allclose(aux, [[3.05, 4.025]])
