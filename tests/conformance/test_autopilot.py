"""Conformance: what the agent relies on an autopilot for (docs/mavlink.md), asserted as the real
ArduPlane 4.6.3 firmware does it, on the firmware and on our SITL.

Each test is one behaviour. A case our SITL does not meet is not parametrised over it; the
comment beside the parametrisation names the difference.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conformance.autopilot_client import metres
from tests.conformance.conftest import HOME
from tests.firmware import ARDUPLANE

BOTH = [ARDUPLANE, "our_sitl"]
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
GUIDED = mavlink.PLANE_MODE_GUIDED
LOITER = mavlink.PLANE_MODE_LOITER


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_heartbeat_identity_and_mode(autopilot):
    autopilot.enter(GUIDED)
    hb = autopilot.heartbeat()
    assert hb.get_srcSystem() == autopilot.sysid
    assert hb.type == mavlink.MAV_TYPE_FIXED_WING
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == GUIDED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    autopilot.enter(LOITER)
    assert autopilot.heartbeat().custom_mode == LOITER


# What the agent asks (docs/mavlink.md): positions and attitude at the control rate (20 Hz), time at 1 Hz.
STREAMS = [
    pytest.param(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT", 20.0, id="GLOBAL_POSITION_INT"),
    pytest.param(mavlink.MAVLINK_MSG_ID_ATTITUDE, "ATTITUDE", 20.0, id="ATTITUDE"),
    pytest.param(mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, "SYSTEM_TIME", 1.0, id="SYSTEM_TIME"),
]


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
@pytest.mark.parametrize("msg_id, name, hz", STREAMS)
def test_set_message_interval_gives_that_rate(autopilot, msg_id, name, hz):
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz) == ACCEPTED
    autopilot.collect(1.0, name)  # let the new interval take over
    msgs = autopilot.collect(max(5.0, 8.0 / hz), name)
    assert 0.75 * hz <= autopilot.rate_hz(msgs) <= 1.25 * hz


# SCHED_LOOP_RATE 50: at most 0.8 x 50 = 40 Hz, an interval of 25 000 us; 24 999 us is already
# too fast (whole milliseconds: 24). A non-zero param3 is DENIED too.
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_set_message_interval_faster_than_40_hz_is_denied(autopilot):
    name, msg_id = "ATTITUDE", mavlink.MAVLINK_MSG_ID_ATTITUDE
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / 40.0) == ACCEPTED
    autopilot.collect(1.0, name)
    assert 0.75 * 40.0 <= autopilot.rate_hz(autopilot.collect(3.0, name)) <= 1.25 * 40.0
    for hz in (49.0, 50.0, 100.0):
        assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz) == DENIED
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 24999.0) == DENIED
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / 20.0, 1.0) == DENIED
    assert 0.75 * 40.0 <= autopilot.rate_hz(autopilot.collect(3.0, name)) <= 1.25 * 40.0  # the rate it had


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_guided_entered_by_do_set_mode(autopilot):
    autopilot.enter(LOITER)
    assert autopilot.set_mode(GUIDED) == ACCEPTED
    autopilot.wait_mode(GUIDED)


def _speed(autopilot, airspeed_m_s: float) -> int:
    return autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, mavlink.SPEED_TYPE_AIRSPEED, airspeed_m_s)


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_guided_change_speed_accepted_in_guided_denied_outside_the_airspeed_range(autopilot):
    autopilot.enter(GUIDED)
    lo = autopilot.param("AIRSPEED_MIN").param_value
    hi = autopilot.param("AIRSPEED_MAX").param_value
    assert 0 < lo < hi
    assert _speed(autopilot, (lo + hi) / 2) == ACCEPTED
    assert _speed(autopilot, hi + 5.0) == DENIED
    assert _speed(autopilot, lo * 0.5) == DENIED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_guided_change_altitude_accepted_in_guided(autopilot):
    autopilot.enter(GUIDED)
    alt_amsl = autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position").alt / 1000.0
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=alt_amsl + 10.0) == ACCEPTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_guided_change_speed_and_altitude_fail_outside_guided(autopilot):
    autopilot.enter(LOITER)
    lo = autopilot.param("AIRSPEED_MIN").param_value
    hi = autopilot.param("AIRSPEED_MAX").param_value
    alt_amsl = autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position").alt / 1000.0
    assert _speed(autopilot, (lo + hi) / 2) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=alt_amsl + 10.0) == FAILED
    autopilot.enter(GUIDED)


# The mode is checked first: outside GUIDED each GUIDED_CHANGE_* is FAILED whatever its parameters.
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_guided_change_commands_outside_guided_fail_before_their_parameters_are_checked(autopilot):
    autopilot.enter(LOITER)
    hi = autopilot.param("AIRSPEED_MAX").param_value
    assert _speed(autopilot, hi + 5.0) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, mavlink.SPEED_TYPE_GROUNDSPEED, 15.0) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=0.0) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=100.0, frame=mavlink.MAV_FRAME_LOCAL_NED) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, mavlink.HEADING_TYPE_COURSE_OVER_GROUND,
                                 400.0, 1.0) == FAILED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 7, 90.0, 1.0) == FAILED
    autopilot.enter(GUIDED)
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, mavlink.HEADING_TYPE_COURSE_OVER_GROUND,
                                 400.0, 1.0) == DENIED
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 7, 90.0, 1.0) == DENIED


ROLL_ONLY = 198  # ignore attitude, throttle, body pitch and yaw rate: the agent's mask
IGNORE_ALL = ROLL_ONLY | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # attitude and every rate


def _fresh_guided_with_attitude_at_20_hz(autopilot) -> None:
    autopilot.fresh_guided()
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                                  1e6 / 20.0) == ACCEPTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_set_attitude_target_takes_the_roll_unless_told_to_ignore_the_attitude_and_the_roll_rate(autopilot):
    _fresh_guided_with_attitude_at_20_hz(autopilot)
    # roll only, at 10 Hz: it banks to 20 degrees and holds them
    held = autopilot.collect_sending(5.0, "ATTITUDE", lambda: autopilot.attitude_target(ROLL_ONLY, 20.0), 0.1)
    rolls = [math.degrees(m.roll) for m in held if m.time_boot_ms >= held[-1].time_boot_ms - 1500]
    assert len(rolls) >= 10 and all(abs(r - 20.0) < 5.0 for r in rolls), rolls
    # then -20 degrees with the attitude and the roll rate ignored, for less than the 3 s after
    # which the last roll lapses: the bank stays at 20
    ignored = autopilot.collect_sending(2.0, "ATTITUDE", lambda: autopilot.attitude_target(IGNORE_ALL, -20.0), 0.1)
    rolls = [math.degrees(m.roll) for m in ignored]
    assert len(rolls) >= 10 and all(abs(r - 20.0) < 7.0 for r in rolls), rolls
    autopilot.fresh_guided()


UNKNOWN_COMMAND = 59999  # no MAV_CMD has this number


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_unknown_command_is_unsupported(autopilot):
    assert UNKNOWN_COMMAND not in mavlink.enums["MAV_CMD"]
    assert autopilot.command_long(UNKNOWN_COMMAND, 1.0) == UNSUPPORTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_param_request_read_of_the_loiter_radius(autopilot):
    value = autopilot.param("WP_LOITER_RAD")
    assert value.param_id == "WP_LOITER_RAD"
    assert math.isfinite(value.param_value) and value.param_value != 0
    assert value.param_count > 0


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_parameter_index_0_is_format_version(autopilot):
    autopilot.drain()
    autopilot.conn.mav.param_request_read_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, b"", 0)
    value = autopilot.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == 0, what="PARAM_VALUE 0")
    assert value.param_id == "FORMAT_VERSION"
    assert value.param_value == 13 and value.param_type == mavlink.MAV_PARAM_TYPE_INT16
    assert value.param_count > 1


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_it_started_on_the_ground_and_utc_came_with_the_gps_fix(autopilot):
    first = autopilot.bring_up.first_ms  # autopilot ms since boot
    assert first["system_time"] < 5_000  # SYSTEM_TIME streamed from the start, without UTC
    assert 8_000 <= first["gps_3d_fix"] <= 13_000
    assert first["gps_3d_fix"] - 1_000 <= first["utc"] <= first["gps_3d_fix"] + 1_500
    assert first["utc"] < first["ekf"] < first["prearm"] <= 27_000
    assert autopilot.bring_up.takeoff_alt_m == 50.0
    assert [p.name for p in autopilot.bring_up.phases] == ["heartbeat", "streams", "ready", "takeoff", "arm",
                                                            "climb", "guided"]


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_empty_mission_counts_0_items_and_holds_home_as_item_0(autopilot):
    autopilot.drain()
    autopilot.conn.mav.mission_request_list_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1)
    count = autopilot.wait(lambda m: m.get_type() == "MISSION_COUNT", what="MISSION_COUNT")
    assert count.count == 0
    autopilot.conn.mav.mission_request_int_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, 0)
    item = autopilot.wait(lambda m: m.get_type() == "MISSION_ITEM_INT", what="MISSION_ITEM_INT 0")
    autopilot.conn.mav.mission_ack_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_MISSION_ACCEPTED)
    lat, lon, alt = (float(v) for v in HOME.split(","))  # where both autopilots were started
    assert item.seq == 0 and item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.frame == mavlink.MAV_FRAME_GLOBAL
    assert (item.x, item.y) == pytest.approx((lat * 1e7, lon * 1e7), abs=2)
    assert item.z == pytest.approx(alt, abs=0.5)


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_unknown_mode_number_is_refused_and_the_mode_kept(autopilot):
    autopilot.enter(GUIDED)
    assert autopilot.set_mode(99) in (FAILED, DENIED)
    assert autopilot.heartbeat().custom_mode == GUIDED


def _airspeed(autopilot, seconds: float) -> float:
    huds = autopilot.collect(seconds, "VFR_HUD")
    return sum(m.airspeed for m in huds[-5:]) / len(huds[-5:])


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_mode_change_forgets_the_guided_airspeed(autopilot):
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_VFR_HUD, 1e6 / 4) == ACCEPTED
    cruise = autopilot.param("AIRSPEED_CRUISE").param_value
    autopilot.enter(GUIDED)
    assert _speed(autopilot, cruise + 6.0) == ACCEPTED
    assert _airspeed(autopilot, 15.0) > cruise + 4.0
    autopilot.enter(LOITER)
    autopilot.enter(GUIDED)  # a fresh GUIDED: back to cruise
    assert _airspeed(autopilot, 20.0) == pytest.approx(cruise, abs=1.5)


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_roll_setpoint_lapses_3_s_after_the_last_one(autopilot):
    _fresh_guided_with_attitude_at_20_hz(autopilot)
    held = autopilot.collect_sending(6.0, "ATTITUDE", lambda: autopilot.attitude_target(ROLL_ONLY, -30.0), 0.1)
    last_ms = held[-1].time_boot_ms  # (the last setpoint went out within 0.1 s of it)
    after = autopilot.collect(6.0, "ATTITUDE")
    released = next(m.time_boot_ms for m in after if abs(math.degrees(m.roll) + 30.0) > 4.0)  # its own bank
    assert 2_700 <= released - last_ms <= 4_200
    autopilot.fresh_guided()


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_guided_heading_never_lapses(autopilot):
    autopilot.fresh_guided()
    position = autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position")
    target_deg = (position.hdg / 100.0 + 90.0) % 360.0
    assert autopilot.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, mavlink.HEADING_TYPE_COURSE_OVER_GROUND,
                                 target_deg, 5.0) == ACCEPTED
    positions = autopilot.collect(20.0, "GLOBAL_POSITION_INT")  # well past the 3 s of a roll setpoint
    late = [m for m in positions if m.time_boot_ms > positions[-1].time_boot_ms - 5_000]
    courses = [math.degrees(math.atan2(m.vy, m.vx)) % 360.0 for m in late]
    assert all(abs((c - target_deg + 180.0) % 360.0 - 180.0) < 8.0 for c in courses), (target_deg, courses)
    assert autopilot.heartbeat().custom_mode == GUIDED
    autopilot.fresh_guided()


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_when_roll_setpoints_stop_it_stays_guided_and_goes_back_towards_its_guided_point(autopilot):
    autopilot.fresh_guided()
    entry = autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position")
    autopilot.collect_sending(25.0, "ATTITUDE", lambda: autopilot.attitude_target(ROLL_ONLY, 0.0), 0.1)  # away
    away = autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position")
    later = autopilot.collect(25.0, "GLOBAL_POSITION_INT")[-1]
    assert autopilot.heartbeat().custom_mode == GUIDED
    assert metres(away, entry) > 300.0
    assert metres(later, entry) < metres(away, entry) - 200.0
    autopilot.fresh_guided()


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_reposition_far_away_is_reported_with_the_latitude_and_longitude_sent(autopilot):
    # what the agent tells its own target point from someone else's by (swarm_agent/loiter_point.py)
    autopilot.fresh_guided()
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                  mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, 2e5) == ACCEPTED
    home_lat, home_lon, home_alt = map(float, HOME.split(","))
    lat_e7, lon_e7 = round((home_lat + 0.3) * 1e7) + 3, round((home_lon - 0.2) * 1e7) - 7  # ~37 km away
    assert autopilot.command_int(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, x=lat_e7, y=lon_e7,
                                 z=home_alt + 150.0) == ACCEPTED
    report = autopilot.wait(lambda m: m.get_type() == "POSITION_TARGET_GLOBAL_INT" and m.lat_int == lat_e7,
                            what="the point reported")
    assert (report.lat_int, report.lon_int) == (lat_e7, lon_e7)
    assert report.coordinate_frame == mavlink.MAV_FRAME_GLOBAL
    autopilot.fresh_guided()


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_the_whole_parameter_list_downloads_with_every_index(autopilot):
    autopilot.drain()
    autopilot.conn.mav.param_request_list_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1)
    first = autopilot.wait(lambda m: m.get_type() == "PARAM_VALUE", what="PARAM_VALUE")
    values = {first.param_index: first}
    while len(values) < first.param_count:
        m = autopilot.wait(lambda m: m.get_type() == "PARAM_VALUE", sim_s=30.0, what=f"{len(values)} of {first.param_count}")
        values[m.param_index] = m
    names = {m.param_id for m in values.values()}
    assert first.param_count > 1000 and set(values) == set(range(first.param_count))
    assert {"FORMAT_VERSION", "SYSID_THISMAV", "SYSID_MYGCS", "ROLL_LIMIT_DEG", "AIRSPEED_CRUISE", "AIRSPEED_MIN",
            "AIRSPEED_MAX", "WP_LOITER_RAD", "TKOFF_ALT", "FS_GCS_ENABL", "FS_LONG_TIMEOUT"} <= names
