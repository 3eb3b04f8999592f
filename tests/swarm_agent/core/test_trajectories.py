"""Desired tracks: exact derivatives, constant speeds, the v_d bound, parsing errors."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.trajectories import (
    Circle,
    DesiredTracks,
    Line,
    Polyline,
    Trajectory,
    TrajectoryError,
    trajectory_from_dict,
)

finite = st.floats(-500, 500, allow_nan=False)
vec = st.tuples(finite, finite)
speed = st.floats(0.1, 30.0)
times = st.floats(0.0, 1000.0)

lines = st.builds(Line, vec, st.tuples(st.floats(-20, 20), st.floats(-20, 20)))
circles = st.builds(Circle, vec, st.floats(1.0, 300.0), speed, st.sampled_from([1, -1]), st.floats(-math.pi, math.pi))
polylines = st.builds(
    Polyline,
    st.lists(st.tuples(finite, finite), min_size=2, max_size=6, unique=True).map(tuple),
    speed,
    st.booleans(),
)


def numeric_velocity(trajectory, t, h=1e-5):
    return (trajectory.position(t + h) - trajectory.position(t - h)) / (2 * h)


@given(st.lists(st.one_of(lines, circles), min_size=1, max_size=3), st.floats(0.01, 1000.0))
def test_velocity_is_the_derivative_of_position(terms, t):
    trajectory = Trajectory(tuple(terms))
    assert np.allclose(trajectory.velocity(t), numeric_velocity(trajectory, t), rtol=1e-5, atol=1e-5)


@given(st.lists(st.one_of(lines, circles, polylines), min_size=1, max_size=3), times)
def test_speed_never_exceeds_the_stated_bound(terms, t):
    trajectory = Trajectory(tuple(terms))
    assert np.hypot(*trajectory.velocity(t)) <= trajectory.max_speed_m_s() + 1e-9


@given(circles, times)
def test_circle_keeps_its_radius_and_speed(circle, t):
    p = Trajectory((circle,)).position(t)
    v = Trajectory((circle,)).velocity(t)
    assert np.hypot(*(p - circle.centre_m)) == pytest.approx(circle.radius_m)
    assert np.hypot(*v) == pytest.approx(circle.speed_m_s)


def test_counter_clockwise_circle_turns_left_seen_from_above():
    c = Trajectory((Circle((0.0, 0.0), 10.0, 1.0, direction=1),))
    assert c.position(0.0) == pytest.approx([10.0, 0.0])
    assert c.velocity(0.0)[1] > 0  # from the east point, counter-clockwise heads north


def test_clockwise_circle_turns_right_seen_from_above():
    c = Trajectory((Circle((0.0, 0.0), 10.0, 1.0, direction=-1),))
    assert c.velocity(0.0)[1] < 0


@given(polylines, times)
def test_polyline_flies_at_constant_speed(poly, t):
    assert np.hypot(*Trajectory((poly,)).velocity(t)) == pytest.approx(poly.speed_m_s)


@given(polylines, st.floats(0.0, 900.0))
def test_polyline_position_is_continuous(poly, t):
    trajectory = Trajectory((poly,))
    h = 1e-4
    jump = np.hypot(*(trajectory.position(t + h) - trajectory.position(t)))
    assert jump <= poly.speed_m_s * h * (1 + 1e-6) + 1e-7


def test_polyline_passes_its_waypoints_in_order():
    poly = Polyline(((0.0, 0.0), (100.0, 0.0), (100.0, 50.0)), 10.0)
    trajectory = Trajectory((poly,))
    assert trajectory.position(10.0) == pytest.approx([100.0, 0.0])
    assert trajectory.position(15.0) == pytest.approx([100.0, 50.0])
    assert trajectory.position(16.0) == pytest.approx([100.0, 60.0])  # continues along the last leg


def test_looping_polyline_returns_to_its_start():
    square = Polyline(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)), 1.0, loop=True)
    assert Trajectory((square,)).position(40.0) == pytest.approx([0.0, 0.0], abs=1e-9)
    assert Trajectory((square,)).position(45.0) == pytest.approx([5.0, 0.0])


def test_paper8_vehicle5_track_matches_the_paper_expression():
    s, R, w = 1 / math.sqrt(2), 40.0, 4 / (5 * 40.0)
    trajectory = trajectory_from_dict({"kind": "sum", "terms": [
        {"kind": "line", "start_m": [-80.0, 80.0], "velocity_m_s": [s, -s]},
        {"kind": "circle", "centre_m": [0.0, 0.0], "radius_m": 20.0, "speed_m_s": 0.4},
    ]})
    for t in (0.0, 37.0, 250.0):
        expected = [s * t - 2 * R + R / 2 * math.cos(w * t), -s * t + 2 * R + R / 2 * math.sin(w * t)]
        assert trajectory.position(t) == pytest.approx(expected)


def test_all_vehicles_evaluated_together_equal_each_alone():
    trajectories = [
        Trajectory((Line((0.0, 0.0), (1.0, 2.0)),)),
        Trajectory((Line((5.0, 0.0), (1.0, 0.0)), Circle((0.0, 0.0), 3.0, 0.5))),
        Trajectory((Polyline(((0.0, 0.0), (10.0, 0.0)), 2.0),)),
    ]
    pos, vel = DesiredTracks(trajectories).evaluate(3.3)
    for k, tr in enumerate(trajectories):
        assert pos[k] == pytest.approx(tr.position(3.3))
        assert vel[k] == pytest.approx(tr.velocity(3.3))


@given(st.lists(st.one_of(lines, polylines), min_size=1, max_size=6), st.lists(times, min_size=1, max_size=4))
def test_one_line_or_polyline_a_vehicle_evaluated_together_is_each_alone_exactly(terms, ts):
    trajectories = [Trajectory((term,)) for term in terms]
    pos, vel = DesiredTracks(trajectories).evaluate(np.array(ts))
    for i, t in enumerate(ts):
        for k, trajectory in enumerate(trajectories):
            alone_pos, alone_vel = DesiredTracks([trajectory]).evaluate(np.array([t]))
            assert np.array_equal(pos[i, k], alone_pos[0, 0]) and np.array_equal(vel[i, k], alone_vel[0, 0])


@given(st.lists(polylines, min_size=1, max_size=6), times, st.floats(0.01, 20.0), st.integers(1, 300),
       st.booleans())
def test_polylines_over_a_run_of_times_are_where_each_time_alone_puts_them_exactly(terms, start, step, count,
                                                                                 backwards):
    """A run of times, as the batch simulator evaluates them, over legs, waypoints and loops'
    ends, in either order: bit for bit the positions and velocities of each time alone."""
    tracks = DesiredTracks([Trajectory((term,)) for term in terms])
    ts = start + step * np.arange(count)
    ts = ts[::-1] if backwards else ts
    pos, vel = tracks.evaluate(ts)
    for i, t in enumerate(ts):
        alone_pos, alone_vel = tracks.evaluate(float(t))
        assert np.array_equal(pos[i], alone_pos) and np.array_equal(vel[i], alone_vel)


@pytest.mark.parametrize(
    "spec, field",
    [
        ({"kind": "orbit"}, "kind"),
        ({"kind": ["line"]}, "kind"),
        ({"kind": "line", "start_m": [0, 0]}, "velocity_m_s"),
        ({"kind": "line", "start_m": [0, float("nan")], "velocity_m_s": [1, 0]}, "start_m"),
        ({"kind": "circle", "centre_m": [0, -1.8e308], "radius_m": 1, "speed_m_s": 1}, "centre_m"),
        ({"kind": "circle", "centre_m": [0, 0], "radius_m": 1, "speed_m_s": 1, "phase_rad": -6e18}, "phase_rad"),
        ({"kind": "circle", "centre_m": [0, 0], "radius_m": -1, "speed_m_s": 1}, "radius_m"),
        ({"kind": "circle", "centre_m": [0, 0], "radius_m": 1, "speed_m_s": 1, "direction": "left"}, "direction"),
        ({"kind": "polyline", "waypoints_m": [[0, 0]], "speed_m_s": 1}, "waypoints_m"),
        ({"kind": "polyline", "waypoints_m": [[0, 0], [0, 0]], "speed_m_s": 1}, "waypoints_m[0]"),
        ({"kind": "line", "start_m": [0, 0], "velocity_m_s": [1, 0], "speed": 3}, "unknown key"),
        ({"kind": "sum", "terms": []}, "terms"),
    ],
)
def test_bad_trajectory_names_the_field(spec, field):
    with pytest.raises(TrajectoryError, match=field.replace("[", r"\[").replace("]", r"\]")):
        trajectory_from_dict(spec, "vehicles[id=1].trajectory")
