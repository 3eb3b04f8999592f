"""ArduPlane's encodings: the setpoints, GUIDED, speed and altitude, and what its HEARTBEAT says."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.autopilots import arduplane
from swarm_agent.messages import Setpoint
from swarm_agent.transport.mavlink_codec import mavlink


def _wire(msg):
    sender = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def _setpoint(agent_time_ms=1234, bank_rad=0.3):
    return Setpoint(agent_time_ms, -0.5, bank_rad, 12.0, 100.0)


@given(st.floats(-1.5, 1.5))
def test_a_bank_is_a_pure_roll_with_mask_198(bank_rad):
    m = _wire(arduplane.attitude_target(_setpoint(bank_rad=bank_rad), 7))
    assert m.get_type() == "SET_ATTITUDE_TARGET" and m.type_mask == arduplane.ATTITUDE_TYPE_MASK == 198
    assert (m.target_system, m.target_component) == (7, mavlink.MAV_COMP_ID_AUTOPILOT1)
    assert m.q == pytest.approx([math.cos(bank_rad / 2), math.sin(bank_rad / 2), 0.0, 0.0], abs=1e-7)
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust) == (0, 0, 0, 0)


def test_the_attitude_time_is_the_agents_milliseconds_modulo_2_32():
    assert _wire(arduplane.attitude_target(_setpoint(agent_time_ms=2**32 + 5), 1)).time_boot_ms == 5


def test_speed_and_altitude_are_command_ints_in_the_global_frame():
    speed, altitude = arduplane.speed_and_altitude_requests(12.0, 684.0)
    assert (speed.command, speed.params, speed.frame) == (
        mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, (arduplane.SPEED_TYPE_AIRSPEED, 12.0, 0), mavlink.MAV_FRAME_GLOBAL)
    assert (altitude.command, altitude.params, altitude.frame) == (
        mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0, 0, 0, 684.0), mavlink.MAV_FRAME_GLOBAL)


def test_the_heartbeat_gives_the_mode_by_name_guided_and_armed():
    beat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mavlink.MAV_MODE_FLAG_SAFETY_ARMED, arduplane.GUIDED, 4, 3)
    assert arduplane.heartbeat_status(beat) == arduplane.AutopilotStatus("GUIDED", True, True)
    beat.custom_mode, beat.base_mode = arduplane.MODE_NUMBERS["LOITER"], 0
    assert arduplane.heartbeat_status(beat) == arduplane.AutopilotStatus("LOITER", False, False)
    beat.custom_mode = 99
    assert arduplane.heartbeat_status(beat).mode_name == "MODE99"


def test_the_guided_target_moves_by_a_reposition_in_the_global_frame_that_never_changes_the_mode():
    from swarm_agent.core.frames import GeoOrigin, geodetic_to_enu
    from swarm_agent.transport.mavlink_link import AutopilotSettings

    origin = GeoOrigin(47.0, 8.0, 400.0)
    link = arduplane.ArduPlane(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), origin)
    (request,) = link.guided_target_requests((350.0, -120.0), 60.0)
    assert (request.command, request.frame) == (mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL)
    assert request.params[:4] == (-1, 0, 0, 0)  # speed unchanged, no mode change, WP_LOITER_RAD, clockwise
    east, north, _ = geodetic_to_enu(request.params[4] / 1e7, request.params[5] / 1e7, origin.alt_m, origin)
    assert (float(east), float(north)) == pytest.approx((350.0, -120.0), abs=0.02)
    assert request.params[6] == 460.0  # the altitude GUIDED holds: 60 m above the origin's 400 m


@given(st.floats(-60_000, 60_000), st.floats(-60_000, 60_000), st.floats(30.0, 1000.0),
       st.floats(-1000.0, 5000.0))
def test_a_guided_point_sent_far_from_the_origin_is_read_back_as_itself_whatever_altitude_is_reported(
        east, north, altitude_m, reported_alt_m):
    from swarm_agent.core.frames import GeoOrigin
    from swarm_agent.transport import mavlink_codec as codec
    from swarm_agent.transport.mavlink_link import AutopilotSettings

    origin = GeoOrigin(-35.363261, 149.165230, 584.0)
    link = arduplane.ArduPlane(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), origin)
    (request,) = link.guided_target_requests((east, north), altitude_m)
    assert request.params[6] == pytest.approx(origin.alt_m + altitude_m)
    # ArduPlane's next_WP_loc keeps the latitude and longitude as sent (integers of 1e-7 degree)
    report = mavlink.MAVLink_position_target_global_int_message(
        7000, mavlink.MAV_FRAME_GLOBAL, 0xFF8, request.params[4], request.params[5], reported_alt_m,
        0, 0, 0, 0, 0, 0, 0, 0)
    target = codec.guided_target(report, origin, boot_to_swarm=100.0)
    assert math.dist(target.position_m, (east, north)) < 0.02  # far inside MATCH_M of loiter_point.py
