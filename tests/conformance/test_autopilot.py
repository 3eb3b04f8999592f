"""Conformance: what the agent relies on an autopilot for (docs/mavlink.md), asserted as the real
ArduPlane 4.6.3 firmware does it, on the firmware and on our SITL.

Each test is one behaviour. A case our SITL does not meet is not parametrised over it; the
comment beside the parametrisation names the difference.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

BOTH = ["arduplane", "our_sitl"]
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


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_set_attitude_target_takes_the_roll_unless_told_to_ignore_the_attitude_and_the_roll_rate(autopilot):
    autopilot.enter(LOITER)
    autopilot.enter(GUIDED)
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                                  1e6 / 20.0) == ACCEPTED
    # roll only, at 10 Hz: it banks to 20 degrees and holds them
    held = autopilot.collect_sending(5.0, "ATTITUDE", lambda: autopilot.attitude_target(ROLL_ONLY, 20.0), 0.1)
    rolls = [math.degrees(m.roll) for m in held if m.time_boot_ms >= held[-1].time_boot_ms - 1500]
    assert len(rolls) >= 10 and all(abs(r - 20.0) < 5.0 for r in rolls), rolls
    # then -20 degrees with the attitude and the roll rate ignored, for less than the 3 s after
    # which the last roll lapses: the bank stays at 20
    ignored = autopilot.collect_sending(2.0, "ATTITUDE", lambda: autopilot.attitude_target(IGNORE_ALL, -20.0), 0.1)
    rolls = [math.degrees(m.roll) for m in ignored]
    assert len(rolls) >= 10 and all(abs(r - 20.0) < 7.0 for r in rolls), rolls
    autopilot.enter(LOITER)
    autopilot.enter(GUIDED)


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
