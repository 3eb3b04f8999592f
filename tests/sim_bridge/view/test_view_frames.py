"""The viewer's frames, built from recorded runs and from observations, without any I/O."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sim_bridge.sitl.truth import TruthState
from sim_bridge.view.frames import (
    AircraftFrame,
    FrameError,
    Observation,
    Scene,
    build_frame,
    closest_pair,
    frame_from_observations,
    frame_from_record,
    frame_json,
    observed_flags,
    pairs_within,
    sample_index,
    scene_from_record,
    scene_json,
)
from swarm_agent.messages import PeerState, PeerStatus
from tests.sim_bridge.records import head_on

EPOCH = 1.7e9
coordinate = st.floats(-1000, 1000, allow_nan=False)
clouds = st.lists(st.tuples(coordinate, coordinate), min_size=0, max_size=12)


def scene(**kw) -> Scene:
    base = dict(name="s", source="live", ids=(1, 2, 3), r_m=4.0, r_alpha_m=19.0, R_m=40.0, duration_s=60.0,
                tracks_m=((), (), ()))
    return Scene(**{**base, **kw})


def truth(sysid: int, t: float, east: float, north: float, phi: float = 0.0) -> TruthState:
    return TruthState(sysid=sysid, mode=15, armed=True, sim_time_s=t, lat_deg=0.0, lon_deg=0.0, east_m=east,
                      north_m=north, alt_m=100.0, heading_cw_from_north_rad=0.0, phi_ccw_from_east_rad=phi,
                      bank_rad=0.0, airspeed_m_s=12.0, groundspeed_m_s=12.0, vel_east_m_s=12.0, vel_north_m_s=0.0,
                      yaw_rate_rad_s=0.0)


def state(vid: int, t: float, pos=(0.0, 0.0), aux=(1.0, 1.0), status=PeerStatus.NOMINAL) -> PeerState:
    return PeerState(vehicle_id=vid, seq=1, time_s=EPOCH + t, position_m=pos, aux_position_m=aux, heading_rad=0.5,
                     speed_m_s=12.0, status=status)


@settings(deadline=None)  # no test here measures time
@given(clouds)
def test_closest_pair_is_the_brute_force_minimum_over_all_pairs(points):
    ids = list(range(1, len(points) + 1))
    distance, pair = closest_pair(ids, np.array(points, dtype=float))
    if len(points) < 2:
        assert distance is None and pair is None
        return
    brute = min(math.dist(points[i], points[j]) for i, j in itertools.combinations(range(len(points)), 2))
    assert distance == pytest.approx(brute, abs=1e-9)
    assert math.dist(points[pair[0] - 1], points[pair[1] - 1]) == pytest.approx(brute, abs=1e-9)


@settings(deadline=None)
@given(clouds, st.floats(0, 2000))
def test_links_are_exactly_the_pairs_within_range(points, range_m):
    ids = [10 * (i + 1) for i in range(len(points))]
    expected = {(ids[i], ids[j]) for i, j in itertools.combinations(range(len(points)), 2)
                if float(np.hypot(*np.subtract(points[i], points[j]))) <= range_m}
    assert set(pairs_within(ids, np.array(points, dtype=float), range_m)) == expected


def test_rows_with_nan_are_left_out_of_the_closest_pair():
    points = np.array([[0.0, 0.0], [np.nan, np.nan], [3.0, 4.0]])
    assert closest_pair([1, 2, 3], points) == (5.0, (1, 3))


def test_a_separation_below_its_limit_is_a_violation():
    a = [AircraftFrame(id=1, x_m=0, y_m=0, heading_rad=0, sample_t_s=0, aux_x_m=0, aux_y_m=0),
         AircraftFrame(id=2, x_m=3, y_m=0, heading_rad=0, sample_t_s=0, aux_x_m=30, aux_y_m=0)]
    frame = build_frame(0.0, None, a, scene(ids=(1, 2), tracks_m=((), ())))
    assert frame.vehicles.violated and not frame.auxiliaries.violated


def test_a_state_older_than_the_agents_threshold_is_stale_and_a_ghost():
    flags = observed_flags(PeerStatus.NOMINAL, 0.6, alive=True, stale_after_s=0.5)
    assert flags.stale and flags.ghost


def test_a_departed_agent_is_a_ghost_without_being_stale():
    flags = observed_flags(PeerStatus.NOMINAL, 0.1, alive=False, stale_after_s=0.5)
    assert flags.ghost and not flags.stale


def test_a_state_saying_its_link_is_lost_is_a_ghost():
    assert observed_flags(PeerStatus.AUTOPILOT_LINK_LOST, 0.1, alive=True, stale_after_s=0.5).ghost


def test_the_agents_own_avoiding_and_not_commanding_bits_are_shown():
    flags = observed_flags(PeerStatus.AVOIDING | PeerStatus.NOT_COMMANDING, 0.1, alive=True, stale_after_s=0.5)
    assert flags.avoiding and flags.not_commanding and not flags.ghost


def test_a_live_aircraft_is_drawn_where_its_truth_puts_it_not_where_its_state_does():
    obs = {1: Observation(truth(1, 10.0, 100.0, 50.0, phi=1.0), state(1, 9.9, pos=(90.0, 40.0)), alive=True)}
    frame = frame_from_observations(obs, {1: (5.0, 6.0)}, EPOCH, 0.5, scene(ids=(1,), tracks_m=((),)), 2.0)
    (a,) = frame.aircraft
    assert (a.x_m, a.y_m, a.heading_rad, a.sample_t_s) == (100.0, 50.0, 1.0, 10.0)
    assert (a.aux_x_m, a.aux_y_m, a.desired_x_m, a.desired_y_m) == (1.0, 1.0, 5.0, 6.0)
    assert a.state_age_s == pytest.approx(0.1) and frame.t_s == 10.0


def test_without_truth_a_live_aircraft_is_drawn_from_its_agents_state():
    obs = {2: Observation(None, state(2, 4.0, pos=(7.0, 8.0)), alive=True)}
    (a,) = frame_from_observations(obs, {}, EPOCH, 0.5, scene(), None).aircraft
    assert (a.x_m, a.y_m, a.sample_t_s) == (7.0, 8.0, pytest.approx(4.0))


def test_an_agent_not_commanding_has_no_auxiliary_in_the_frame():
    obs = {1: Observation(truth(1, 1.0, 0.0, 0.0), state(1, 1.0, status=PeerStatus.NOT_COMMANDING), alive=True)}
    (a,) = frame_from_observations(obs, {}, EPOCH, 0.5, scene(), None).aircraft
    assert a.aux_x_m is None and a.flags.not_commanding


def test_nothing_heard_gives_no_frame():
    assert frame_from_observations({}, {}, EPOCH, 0.5, scene(), None) is None


def test_a_replayed_frame_is_the_recorded_sample():
    record = head_on()
    frame = frame_from_record(record, 20, scene_from_record(record), 1.0)
    assert frame.t_s == record.t_s[20]
    for n, a in enumerate(frame.aircraft):
        assert (a.x_m, a.y_m) == tuple(record.position_m[20, n])
        assert (a.aux_x_m, a.aux_y_m) == tuple(record.aux_position_m[20, n])


def test_replay_picks_the_last_sample_at_or_before_the_time_asked():
    record = head_on(dt=0.5)
    assert [sample_index(record, t) for t in (-1.0, 0.0, 0.7, 1.0, 1e9)] == [0, 0, 1, 2, len(record.t_s) - 1]


def test_the_scene_of_a_record_carries_its_radii_and_one_track_per_vehicle():
    record = head_on()
    s = scene_from_record(record)
    assert (s.r_m, s.r_alpha_m, s.R_m) == (4.0, 19.14, 40.0) and len(s.tracks_m) == 2 and s.source == "replay"


def test_the_json_frame_names_its_units():
    record = head_on()
    message = frame_json(frame_from_record(record, 0, scene_from_record(record), None))
    assert message["type"] == "frame" and {"t_s", "links", "min_vehicle_distance", "min_aux_distance"} <= set(message)
    assert {"x_m", "y_m", "heading_rad", "aux_x_m", "desired_x_m", "ghost"} <= set(message["aircraft"][0])
    assert scene_json(scene_from_record(record))["type"] == "scene"


def test_a_non_finite_position_is_refused_naming_the_field():
    with pytest.raises(FrameError) as err:
        AircraftFrame(id=1, x_m=math.nan, y_m=0, heading_rad=0, sample_t_s=0)
    assert err.value.field == "x_m"


def test_a_scene_needs_one_track_per_vehicle():
    with pytest.raises(FrameError) as err:
        scene(tracks_m=((),))
    assert err.value.field == "tracks_m"
