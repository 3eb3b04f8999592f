"""Conformance: the GUIDED target point, on the firmware and on our SITL (docs/mavlink.md, "When
the agent stops" and "Operator handoff"): where it is reported, how a reposition and a ground
station's go-to move it, what the aircraft does with it when a roll stream stops, and how the
autopilot passes a command for its companion computer on."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conformance.autopilot_client import metres
from tests.conformance.conftest import SYSID
from tests.firmware import ARDUPLANE

BOTH = [ARDUPLANE, "our_sitl"]
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
GUIDED = mavlink.PLANE_MODE_GUIDED
LOITER = mavlink.PLANE_MODE_LOITER
ROLL_ONLY = 198
COMPANION = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
LOITER_FLOWN_M = 80.0 + 15.0  # plane.parm's WP_LOITER_RAD and what the firmware flies beyond it


def _fresh_guided(autopilot) -> None:
    for msg_id in (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                   mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e5) == ACCEPTED  # 10 Hz
    autopilot.fresh_guided()


def _target_after(autopilot, time_boot_ms: int):
    return autopilot.wait(lambda m: m.get_type() == "POSITION_TARGET_GLOBAL_INT" and m.time_boot_ms > time_boot_ms,
                          what="POSITION_TARGET_GLOBAL_INT")


def _position(autopilot):
    return autopilot.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", what="position")


def _reposition_here(autopilot):
    here = _position(autopilot)
    result = autopilot.command_int(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, here.lat, here.lon, here.alt / 1e3,
                                   frame=mavlink.MAV_FRAME_GLOBAL)
    assert result == ACCEPTED
    return here


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_the_guided_target_is_reported_and_is_where_guided_was_entered(autopilot):
    _fresh_guided(autopilot)
    entry = _position(autopilot)
    target = _target_after(autopilot, entry.time_boot_ms)
    assert target.coordinate_frame == mavlink.MAV_FRAME_GLOBAL
    assert metres(target, entry) < 30.0  # the position when GUIDED began, up to a second earlier


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_reposition_moves_the_target_and_leaves_a_roll_stream_alone(autopilot):
    _fresh_guided(autopilot)
    errors, last = [], None
    for k in range(8):  # 8 s: a +-20 deg roll stream, 2 s each way, a reposition to where it is each second
        roll = 20.0 if k // 2 % 2 else -20.0
        last = _reposition_here(autopilot)
        attitudes = autopilot.collect_sending(1.0, "ATTITUDE", lambda: autopilot.attitude_target(ROLL_ONLY, roll), 0.1)
        if k % 2:  # the second second of each: the roll has settled
            errors += [abs(math.degrees(m.roll) - roll) for m in attitudes]
    target = _target_after(autopilot, last.time_boot_ms)
    assert metres(target, last) < 1.0
    assert max(errors) < 6.0, max(errors)  # the roll followed the stream, not the new point

    flown = autopilot.collect(60.0, "GLOBAL_POSITION_INT")  # the stream lapses: back to the point
    assert autopilot.heartbeat().custom_mode == GUIDED
    assert max(metres(m, last) for m in flown[len(flown) // 2:]) < 1.2 * LOITER_FLOWN_M


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_ground_stations_go_to_moves_the_target_in_guided_only(autopilot):
    _fresh_guided(autopilot)
    here = _position(autopilot)
    north = here.lat + int(500.0 / 0.0111)  # 500 m north

    def go_to():
        autopilot.drain()
        autopilot.conn.mav.mission_item_int_send(
            SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mavlink.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0, north, here.lon, 60.0)  # current = 2: a go-to
        return autopilot.wait(lambda m: m.get_type() == "MISSION_ACK", what="MISSION_ACK").type

    assert go_to() == mavlink.MAV_MISSION_ACCEPTED
    target = _target_after(autopilot, here.time_boot_ms)
    assert abs(target.lat_int - north) < 10 and abs(target.lon_int - here.lon) < 10
    autopilot.enter(LOITER)
    assert go_to() == mavlink.MAV_MISSION_ERROR
    autopilot.enter(GUIDED)


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_command_for_the_companion_is_passed_on_to_it_and_its_answer_back(autopilot):
    companion = mavutil.mavlink_connection(autopilot.companion_url, source_system=SYSID, source_component=COMPANION)
    try:
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # the autopilot learns where the companion is from what it sends
            companion.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.2)
        autopilot.drain()
        autopilot.conn.mav.command_long_send(SYSID, COMPANION, mavlink.MAV_CMD_DO_GUIDED_MASTER, 0,
                                             SYSID, COMPANION, 0, 0, 0, 0, 0)
        command = companion.recv_match(type="COMMAND_LONG", blocking=True, timeout=10)
        assert command is not None and command.command == mavlink.MAV_CMD_DO_GUIDED_MASTER
        assert (command.get_srcSystem(), command.target_component) == (255, COMPANION)
        companion.mav.command_ack_send(command.command, ACCEPTED, 0, 0, command.get_srcSystem(),
                                       command.get_srcComponent())
        ack = autopilot.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.get_srcComponent() == COMPANION,
                             what="the companion's COMMAND_ACK")
        assert (ack.command, ack.result) == (mavlink.MAV_CMD_DO_GUIDED_MASTER, ACCEPTED)
    finally:
        companion.close()
