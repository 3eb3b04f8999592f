"""Mission items to tracks (swarm_agent/core/missions.py): which items make a track, the
geodetic-to-swarm-frame conversion, and the polyline's own checks."""

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from swarm_agent.core.frames import CMAC, GeoOrigin, enu_to_geodetic
from swarm_agent.core.missions import MissionError, MissionItem, track_from_items
from swarm_agent.core.trajectories import Polyline


def waypoint(lat_deg, lon_deg, seq=1, command=16, frame=3):
    return MissionItem(seq, frame, command, (0.0, 0.0, 0.0, 0.0), lat_deg, lon_deg, 100.0, f"item {seq}")


def item_at(east_m, north_m, origin=CMAC, **kw):
    lat, lon, _ = enu_to_geodetic(east_m, north_m, 0.0, origin)
    return waypoint(round(lat, 7), round(lon, 7), **kw)  # MISSION_ITEM_INT's 1e-7 degree


EARTH_RADIUS_MIN_M = 6.335e6  # WGS-84's smallest radius of curvature (meridional, at the equator)


def rules(exc) -> list[str]:
    return [v.rule for v in exc.value.violations]


points = st.lists(st.tuples(st.floats(-10_000, 10_000), st.floats(-10_000, 10_000)), min_size=2, max_size=6)
# away from latitude = longitude = 0, which ArduPilot reads as "here" (refused below)
origins = st.builds(GeoOrigin, st.floats(1, 80) | st.floats(-80, -1), st.floats(-179, 179), st.floats(-100, 3000))


@given(points, origins)
def test_waypoints_converted_to_the_swarm_frame_come_back_where_they_were_planned(planned, origin):
    spaced = [(e + 100.0 * k, n) for k, (e, n) in enumerate(planned)]
    assume(all(math.dist(a, b) > 1.0 for a, b in zip(spaced, spaced[1:])))  # no zero-length leg
    items = [item_at(e, n, origin, seq=k + 1) for k, (e, n) in enumerate(spaced)]
    (term,) = track_from_items(items, origin, 12.0, False, "test").terms
    assert isinstance(term, Polyline)
    for got, want in zip(term.waypoints_m, spaced):
        # 1e-7 degree is 1.1 cm; a waypoint taken at the origin's altitude rather than on the
        # tangent plane (d^2 / 2R below it) moves in by d^3 / 2R^2 (3.7 cm at 14.5 km)
        d = math.hypot(*want)
        assert got == pytest.approx(want, abs=0.02 + 1.1 * d**3 / (2 * EARTH_RADIUS_MIN_M**2))


def test_the_track_starts_at_the_first_waypoint_and_flies_at_the_speed_asked():
    track = track_from_items([item_at(0, 0), item_at(1000, 0, seq=2)], CMAC, 14.0, False, "test")
    assert track.position(0.0) == pytest.approx([0, 0], abs=0.02)
    assert track.position(10.0) == pytest.approx([140, 0], abs=0.02)
    assert track.terms[0].loop is False


def test_a_looping_mission_flies_back_to_its_first_waypoint():
    track = track_from_items([item_at(0, 0), item_at(100, 0, seq=2), item_at(100, 100, seq=3)], CMAC, 10.0,
                             True, "test")
    assert track.position(34.142) == pytest.approx([0, 0], abs=0.03)


@pytest.mark.parametrize("command", [22, 21, 17, 19, 20, 178, 177])
def test_any_command_but_nav_waypoint_is_refused_naming_it_and_its_item(command):
    with pytest.raises(MissionError) as exc:
        track_from_items([item_at(0, 0), item_at(100, 0, seq=2, command=command)], CMAC, 10.0, False, "f.plan")
    assert rules(exc) == ["mission_command"]
    assert exc.value.violations[0].item == "item 2" and str(command) in str(exc.value)
    assert exc.value.source == "f.plan"


def test_a_waypoint_in_a_local_frame_is_refused():
    with pytest.raises(MissionError) as exc:
        track_from_items([item_at(0, 0), item_at(100, 0, seq=2, frame=1)], CMAC, 10.0, False, "test")
    assert rules(exc) == ["mission_frame"]


def test_a_waypoint_at_latitude_and_longitude_zero_is_refused():
    with pytest.raises(MissionError) as exc:
        track_from_items([item_at(0, 0), waypoint(0.0, 0.0, seq=2)], CMAC, 10.0, False, "test")
    assert rules(exc) == ["mission_position"]


def test_every_bad_item_is_reported_at_once():
    items = [item_at(0, 0, command=22), item_at(100, 0, seq=2, frame=4), waypoint(91.0, 0.0, seq=3)]
    with pytest.raises(MissionError) as exc:
        track_from_items(items, CMAC, 10.0, False, "test")
    assert rules(exc) == ["mission_command", "mission_frame", "mission_position"]


def test_a_mission_without_waypoints_is_refused_as_empty():
    with pytest.raises(MissionError) as exc:
        track_from_items([], CMAC, 10.0, False, "autopilot")
    assert rules(exc) == ["mission_empty"]


def test_a_single_waypoint_breaks_the_polyline_rule():
    with pytest.raises(MissionError) as exc:
        track_from_items([item_at(0, 0)], CMAC, 10.0, False, "test")
    assert rules(exc) == ["trajectory"] and "mission: waypoints: needs at least two" in str(exc.value)


def test_a_repeated_waypoint_is_refused_naming_its_item():
    with pytest.raises(MissionError) as exc:
        track_from_items([item_at(0, 0), item_at(0, 0, seq=2), item_at(9, 9, seq=3)], CMAC, 10.0, False, "test")
    assert rules(exc) == ["trajectory"]
    assert "mission: waypoint 0 (item 1): repeats the next waypoint" in str(exc.value)
