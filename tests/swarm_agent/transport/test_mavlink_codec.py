"""MAVLink encode and decode without a connection: telemetry, yaw rate, time base, commands."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.autopilots.base import AutopilotStatus, CommandRequest, CompanionStatus
from swarm_agent.core.frames import GeoOrigin
from swarm_agent.transport import mavlink_codec as codec
from swarm_agent.transport.mavlink_codec import NoTelemetry, mavlink

ORIGIN = GeoOrigin(47.0, 8.0, 400.0)
GUIDED = AutopilotStatus("GUIDED", True, True)


def _wire(msg):
    """``msg`` as it arrives: packed by system 1's autopilot, then decoded (float32 fields)."""
    sender = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def _position(time_boot_ms=7050, lat=470000000, lon=80000000, alt_mm=500000, vx=0, vy=1200, hdg=9000):
    return _wire(mavlink.MAVLink_global_position_int_message(time_boot_ms, lat, lon, alt_mm, 100000,
                                                             vx, vy, 0, hdg))


def _attitude(roll, pitch, q, r):
    return _wire(mavlink.MAVLink_attitude_message(0, roll, pitch, 0.0, 0.0, q, r))


# --- ATTITUDE ------------------------------------------------------------------------------


@given(st.floats(-1.2, 1.2), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))
def test_body_rates_give_the_euler_yaw_rate(bank_rad, pitch_rad, psi_dot_rad_s):
    q = psi_dot_rad_s * math.sin(bank_rad) * math.cos(pitch_rad)
    r = psi_dot_rad_s * math.cos(bank_rad) * math.cos(pitch_rad)
    assert codec.euler_yaw_rate_rad_s(_attitude(bank_rad, pitch_rad, q, r)) == pytest.approx(psi_dot_rad_s, abs=1e-5)


@pytest.mark.parametrize("roll, pitch, q, r", [(math.inf, 0, 0, 0.1), (0, math.nan, 0, 0.1), (0, 0, 0, math.inf),
                                               (0, math.pi / 2, 0, 0.1)])
def test_a_non_finite_or_vertical_attitude_gives_no_yaw_rate(roll, pitch, q, r):
    assert codec.euler_yaw_rate_rad_s(_attitude(roll, pitch, q, r)) is None


ATTITUDES = [(7000, 0.10), (7050, 0.20), (7100, 0.40)]


@pytest.mark.parametrize("time_boot_ms, expected", [
    (7050, (0.20, 0)),  # the ATTITUDE of the position's own instant, not the last one (0.40)
    (7075, (pytest.approx(0.30), 25)),  # between two: interpolated in time
    (7060, (pytest.approx(0.24), 10)),
    (6900, (0.10, 100)),  # before the first or after the last: the nearest
    (7180, (0.40, 80)),
])
def test_a_position_takes_the_yaw_rate_at_its_own_time(time_boot_ms, expected):
    assert codec.yaw_rate_at(ATTITUDES, time_boot_ms) == expected


@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=32, unique=True).map(sorted),
       st.integers(-100, 10_100))
def test_the_yaw_rate_at_a_time_comes_from_the_attitudes_either_side_of_it(times_ms, time_boot_ms):
    attitudes = [(t, t / 1000.0) for t in times_ms]  # a rate that grows linearly with time
    rate, distance_ms = codec.yaw_rate_at(attitudes, time_boot_ms)
    nearest_ms = min(times_ms, key=lambda t: abs(t - time_boot_ms))
    assert distance_ms == abs(nearest_ms - time_boot_ms)
    inside = times_ms[0] <= time_boot_ms <= times_ms[-1]
    assert rate == pytest.approx(time_boot_ms / 1000.0 if inside else nearest_ms / 1000.0)


def test_without_attitudes_there_is_no_yaw_rate():
    assert codec.yaw_rate_at([], 7000) is None


# --- SYSTEM_TIME ---------------------------------------------------------------------------


@given(st.integers(1, 2**63 - 1), st.integers(0, 2**32 - 1))
def test_system_time_gives_utc_minus_boot_time(unix_us, boot_ms):
    offset = codec.boot_to_swarm_s(_wire(mavlink.MAVLink_system_time_message(unix_us, boot_ms)))
    assert offset == unix_us / 1e6 - boot_ms / 1e3


def test_system_time_without_utc_gives_no_offset():
    assert codec.boot_to_swarm_s(_wire(mavlink.MAVLink_system_time_message(0, 5500))) is None


# --- GLOBAL_POSITION_INT -------------------------------------------------------------------


def test_a_position_at_the_origin_is_stamped_on_the_swarm_time_base():
    t = codec.telemetry(_position(time_boot_ms=7050, lat=470000000, lon=80000000), ORIGIN, 1_700_000_000 - 7.0,
                        0.25, GUIDED)
    assert t.swarm_time_s == pytest.approx(1_700_000_000.05)
    assert t.position_m == pytest.approx((0.0, 0.0), abs=1e-6)
    assert t.turn_rate_rad_s == -0.25  # omega = -psi-dot
    assert (t.mode_name, t.guided) == ("GUIDED", True)


@given(st.integers(-3000, 3000), st.integers(-3000, 3000))
def test_the_course_is_the_velocitys_direction_counter_clockwise_from_east(vx_cm_s, vy_cm_s):
    v_north, v_east = vx_cm_s / 100.0, vy_cm_s / 100.0
    speed = math.hypot(v_north, v_east)
    t = codec.telemetry(_position(vx=vx_cm_s, vy=vy_cm_s, hdg=4500), ORIGIN, 0.0, 0.0, GUIDED)
    assert t.ground_speed_m_s == pytest.approx(speed)
    expected = math.atan2(v_north, v_east) if speed >= codec.SLOW_GROUND_SPEED_M_S else math.pi / 4  # hdg 45 deg
    assert t.course_ccw_from_east_rad == pytest.approx(expected)


@pytest.mark.parametrize("offset, position, reason", [
    (None, _position(), "no_swarm_time"),
    (0.0, _position(lat=0, lon=0), "no_position"),
    (0.0, _position(vx=50, vy=0, hdg=codec.UNKNOWN_HEADING_CDEG), "no_heading"),
])
def test_a_position_that_gives_no_telemetry_says_why(offset, position, reason):
    with pytest.raises(NoTelemetry) as raised:
        codec.telemetry(position, ORIGIN, offset, 0.0, GUIDED)
    assert raised.value.reason == reason


def test_before_any_heartbeat_the_mode_is_unknown_and_not_guided():
    t = codec.telemetry(_position(), ORIGIN, 0.0, 0.0, None)
    assert (t.mode_name, t.guided) == ("UNKNOWN", False)


# --- commands ------------------------------------------------------------------------------


@given(st.lists(st.floats(-1e6, 1e6), max_size=codec.COMMAND_PARAMS))
def test_command_parameters_are_padded_with_zeros_to_seven(params):
    p = codec.padded(tuple(params))
    assert len(p) == codec.COMMAND_PARAMS and p[:len(params)] == params and not any(p[len(params):])


def test_more_than_seven_command_parameters_are_refused():
    with pytest.raises(ValueError):
        codec.padded((0,) * 8)


@given(st.integers(0, 2))
def test_a_command_long_carries_its_try_number_as_confirmation(attempt):
    m = _wire(codec.command_message(CommandRequest(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), 7, attempt))
    assert m.get_type() == "COMMAND_LONG"
    assert (m.target_system, m.target_component, m.command, m.confirmation) == (
        7, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, attempt)
    assert [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7] == [1, 0, 0, 0, 0, 0, 0]


def test_a_command_int_goes_in_its_frame_with_x_and_y_as_integers():
    request = CommandRequest(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0, 12.7, -3.2, 684.0),
                             frame=mavlink.MAV_FRAME_GLOBAL)
    m = _wire(codec.command_message(request, 7))
    assert m.get_type() == "COMMAND_INT" and (m.frame, m.command, m.current, m.autocontinue) == (
        mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0)
    assert (m.x, m.y, m.z) == (12, -3, 684.0)


def test_a_command_is_described_with_its_label_and_every_parameter():
    assert codec.describe(CommandRequest(176, (1, 15), label="GUIDED")) == "DO_SET_MODE GUIDED (1, 15)"
    assert codec.describe(CommandRequest(511, (33, 50000.0))) == "SET_MESSAGE_INTERVAL (33, 50000)"


@given(st.floats(1.0, 100.0))
def test_the_streams_are_asked_at_the_control_rate_and_the_clock_at_1_hz(rate_hz):
    requests = codec.stream_requests(rate_hz)
    assert {r.command for r in requests} == {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert [r.params for r in requests] == [
        (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 / rate_hz), (mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e6 / rate_hz),
        (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, 1e6 / rate_hz), (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6),
        (mavlink.MAVLINK_MSG_ID_WIND, 1e6)]


def test_refusals_are_every_answer_but_accepted_and_in_progress():
    answers = [mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_DENIED,
               mavlink.MAV_RESULT_FAILED]
    assert codec.refusals(answers) == [mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_FAILED]
    assert codec.result_name(mavlink.MAV_RESULT_DENIED) == "MAV_RESULT_DENIED"


@pytest.mark.parametrize("status, state", [(CompanionStatus.ACTIVE, mavlink.MAV_STATE_ACTIVE),
                                           (CompanionStatus.STANDBY, mavlink.MAV_STATE_STANDBY),
                                           (CompanionStatus.CRITICAL, mavlink.MAV_STATE_CRITICAL)])
def test_the_companion_heartbeat_is_an_onboard_controller_with_its_status(status, state):
    m = _wire(codec.companion_heartbeat(status))
    assert (m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version) == (
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, state, 3)


def test_a_parameter_is_asked_for_by_name_and_its_value_named_back():
    ask = _wire(codec.param_request_read("WP_LOITER_RAD", 7))
    assert (ask.target_system, ask.target_component, ask.param_id, ask.param_index) == (
        7, mavlink.MAV_COMP_ID_AUTOPILOT1, "WP_LOITER_RAD", -1)
    value = _wire(mavlink.MAVLink_param_value_message(b"WP_LOITER_RAD", -80.0, mavlink.MAV_PARAM_TYPE_REAL32, 900, 3))
    assert codec.param_name(value) == "WP_LOITER_RAD"


def test_the_guided_target_is_placed_in_the_swarm_frame_on_the_swarm_time_base():
    from swarm_agent.core.frames import enu_to_geodetic

    lat, lon, _ = enu_to_geodetic(250.0, -80.0, 60.0, ORIGIN)
    m = mavlink.MAVLink_position_target_global_int_message(42_000, mavlink.MAV_FRAME_GLOBAL, 0xFFF8,
                                                           round(float(lat) * 1e7), round(float(lon) * 1e7), 460.0,
                                                           0, 0, 0, 0, 0, 0, 0, 0)
    target = codec.guided_target(m, ORIGIN, boot_to_swarm=1_700_000_000.0)
    assert target.swarm_time_s == pytest.approx(1_700_000_042.0)
    assert target.position_m == pytest.approx((250.0, -80.0), abs=0.02)
    assert codec.guided_target(m, ORIGIN, boot_to_swarm=None) is None  # no time base yet
    m.lat_int = m.lon_int = 0
    assert codec.guided_target(m, ORIGIN, boot_to_swarm=1.0) is None  # no point (MANUAL's next_WP_loc)


@pytest.mark.parametrize("command, p1, p2, intent", [
    (mavlink.MAV_CMD_DO_GUIDED_MASTER, 1, 191, "HAND_BACK"),
    (mavlink.MAV_CMD_DO_GUIDED_MASTER, 255, 190, "TAKE_OVER"),
    (mavlink.MAV_CMD_DO_SET_MODE, 1, 15, "UNSUPPORTED"),
])
def test_a_command_to_the_agents_component_is_an_operator_command(command, p1, p2, intent):
    m = mavlink.MAVLink_command_long_message(1, 191, command, 0, p1, p2, 0, 0, 0, 0, 0)
    m._header.srcSystem, m._header.srcComponent = 255, 190
    got = codec.operator_command(m, system_id=1, component_id=191)
    assert (got.intent.name, got.command, got.source_system, got.source_component) == (intent, command, 255, 190)
    m.target_component = 1  # the autopilot's
    assert codec.operator_command(m, system_id=1, component_id=191) is None


def test_the_agents_answer_goes_to_whoever_asked():
    from swarm_agent.autopilots.base import Answer, Intent, OperatorCommand

    ack = codec.command_ack(OperatorCommand(Intent.HAND_BACK, mavlink.MAV_CMD_DO_GUIDED_MASTER, 255, 190),
                            Answer.REJECTED)
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (
        mavlink.MAV_CMD_DO_GUIDED_MASTER, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, 255, 190)


@pytest.mark.parametrize("from_deg, expected", [(0.0, (0.0, -5.0)), (90.0, (-5.0, 0.0)), (225.0, (3.5355, 3.5355))])
def test_the_wind_from_where_it_comes_is_where_the_air_moves_to(from_deg, expected):
    wind = mavlink.MAVLink_wind_message(from_deg, 5.0, 0.0)
    assert codec.wind_en_m_s(wind) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("direction, speed", [(math.inf, 5.0), (-math.inf, 5.0), (math.nan, 5.0), (90.0, math.inf),
                                              (90.0, math.nan)])
def test_a_wind_of_no_finite_direction_or_speed_gives_none(direction, speed):
    assert codec.wind_en_m_s(mavlink.MAVLink_wind_message(direction, speed, 0.0)) is None


# --- traffic (ADSB_VEHICLE) ----------------------------------------------------------------------

_ALL_VALID = 0x1FF  # every bit ArduPilot's simulated ADS-B sets: coords, altitude, heading, velocity, ...


def _adsb(**fields):
    """An ADSB_VEHICLE as it arrives from the autopilot's ADS-B list, at ORIGIN unless told."""
    values = dict(ICAO_address=0xA1B2C3, lat=470000000, lon=80000000,
                  altitude_type=mavlink.ADSB_ALTITUDE_TYPE_PRESSURE_QNH, altitude=700_000, heading=9000,
                  hor_velocity=2500, ver_velocity=-150, callsign=b"SIM1234", emitter_type=mavlink.ADSB_EMITTER_TYPE_LIGHT,
                  tslc=1, flags=_ALL_VALID, squawk=1200)
    values.update(fields)
    return _wire(mavlink.MAVLink_adsb_vehicle_message(**values))


def test_an_adsb_report_gives_position_altitude_velocity_and_the_time_of_its_position():
    r = codec.traffic_report(_adsb(), ORIGIN, received_s=1000.0)
    assert r.icao_address == 0xA1B2C3 and r.time_s == 999.0  # received less tslc
    assert r.position_m == pytest.approx((0.0, 0.0), abs=0.02)
    assert r.altitude_m == 700.0 and r.climb_m_s == -1.5  # ver_velocity: up positive
    assert r.velocity_en_m_s == pytest.approx((25.0, 0.0), abs=1e-12)  # heading 90 deg: due east
    assert r.emitter_type == mavlink.ADSB_EMITTER_TYPE_LIGHT


def test_a_report_without_valid_heading_or_velocity_gives_no_velocity():
    for missing in (mavlink.ADSB_FLAGS_VALID_HEADING, mavlink.ADSB_FLAGS_VALID_VELOCITY):
        assert codec.traffic_report(_adsb(flags=_ALL_VALID & ~missing), ORIGIN, 0.0).velocity_en_m_s is None
    no_altitude = codec.traffic_report(_adsb(flags=_ALL_VALID & ~mavlink.ADSB_FLAGS_VALID_ALTITUDE), ORIGIN, 0.0)
    assert no_altitude.altitude_m is None


@pytest.mark.parametrize("fields, reason", [
    ({"flags": _ALL_VALID & ~mavlink.ADSB_FLAGS_VALID_COORDS}, "traffic_no_position"),
    ({"ICAO_address": 0x1000000}, "traffic_address"),
    ({"ICAO_address": 0}, "traffic_address"),
    ({"lat": 0, "lon": 0}, "traffic_position"),
    ({"lat": 910_000_000}, "traffic_position"),
    ({"lon": -1_810_000_000}, "traffic_position"),
    ({"lat": -890_000_000}, "traffic_position"),  # a valid place, far beyond any swarm frame
])
def test_a_report_that_gives_no_traffic_says_why(fields, reason):
    with pytest.raises(codec.NoTraffic) as exc:
        codec.traffic_report(_adsb(**fields), ORIGIN, 0.0)
    assert exc.value.reason == reason


@given(st.integers(0, 2**32 - 1), st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**16 - 1), st.integers(0, 2**16 - 1), st.integers(-2**15, 2**15 - 1), st.integers(0, 255),
       st.integers(0, 2**16 - 1))
def test_any_adsb_report_decodes_or_is_refused_by_reason(icao, lat, lon, heading, speed, climb, tslc, flags):
    try:
        r = codec.traffic_report(_adsb(ICAO_address=icao, lat=lat, lon=lon, heading=heading, hor_velocity=speed,
                                       ver_velocity=climb, tslc=tslc, flags=flags), ORIGIN, 100.0)
    except codec.NoTraffic as exc:
        assert exc.reason.startswith("traffic_")
        return
    assert all(math.isfinite(x) for x in r.position_m) and r.time_s == 100.0 - tslc
