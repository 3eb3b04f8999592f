"""MAVLink to the agent's messages and back, for any MAVLink autopilot: no sockets, no clock.

Frames: GLOBAL_POSITION_INT gives lat/lon and a NED velocity; the agent's heading phi is the
course over ground counter-clockwise from east, ``atan2(v_north, v_east)``; ATTITUDE's body
rates and angles give the Euler yaw rate psi-dot (positive turning right), and omega = -psi-dot.
A position is paired with the ATTITUDE of its own instant by ``time_boot_ms`` (``yaw_rate_at``),
not with whichever came last: an autopilot may send a step's position before its attitude.

Time: a sample is stamped on the swarm time base (UTC), boot time plus SYSTEM_TIME's offset;
without that offset there is no telemetry.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: MAVLink 2 framing from the start

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarm_agent.autopilots.base import (  # noqa: E402
    Answer,
    AutopilotStatus,
    CommandRequest,
    CompanionStatus,
    GuidedTarget,
    Intent,
    OperatorCommand,
)
from swarm_agent.core.frames import (  # noqa: E402
    SLOW_GROUND_SPEED_M_S,
    GeoOrigin,
    geodetic_to_enu,
    heading_cw_from_north_to_phi,
    yaw_rate_to_turn_rate,
)
from swarm_agent.core.missions import MissionItem  # noqa: E402
from swarm_agent.messages import MAX_ABS_COORDINATE_M, MAX_ICAO_ADDRESS, Telemetry, TrafficReport  # noqa: E402

UNKNOWN_HEADING_CDEG = 65535  # GLOBAL_POSITION_INT.hdg when the autopilot does not know it
COMMAND_PARAMS = 7  # param1..param7 of COMMAND_LONG (COMMAND_INT: param1..4, x, y, z)
COMPANION_STATES = {CompanionStatus.ACTIVE: mavlink.MAV_STATE_ACTIVE, CompanionStatus.STANDBY: mavlink.MAV_STATE_STANDBY,
                    CompanionStatus.CRITICAL: mavlink.MAV_STATE_CRITICAL}
_NOT_REFUSALS = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS)


class NoTelemetry(ValueError):
    """A position sample that gives no telemetry; ``reason`` is a short counter key."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class NoTraffic(ValueError):
    """An ADSB_VEHICLE that gives no traffic report; ``reason`` is a short counter key."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


_TRAFFIC_VELOCITY = mavlink.ADSB_FLAGS_VALID_HEADING | mavlink.ADSB_FLAGS_VALID_VELOCITY


# --- decoding ------------------------------------------------------------------------------


def euler_yaw_rate_rad_s(attitude) -> float | None:
    """ATTITUDE -> psi-dot, or None for non-finite values or a vertical pitch.

    ATTITUDE's rates are body rates; the heading turns at the Euler yaw rate
    psi-dot = (q sin(roll) + r cos(roll)) / cos(pitch), not at r (r = psi-dot cos(bank) in a
    level coordinated turn)."""
    return euler_yaw_rate_of(attitude.roll, attitude.pitch, attitude.pitchspeed, attitude.yawspeed)


def euler_yaw_rate_of(roll: float, pitch: float, q: float, r: float) -> float | None:
    """psi-dot from roll, pitch and the body rates q, r (rad, rad/s); None as above."""
    if not (all(map(math.isfinite, (roll, pitch, q, r))) and math.cos(pitch) > 1e-6):
        return None
    return (q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch)


def yaw_rate_at(attitudes: Sequence[tuple[int, float]], time_boot_ms: int) -> tuple[float, int] | None:
    """(psi-dot at ``time_boot_ms``, ms from there to the nearest ATTITUDE), from ``attitudes``:
    (time_boot_ms, psi-dot) in increasing time. None without any.

    An ATTITUDE of the same instant gives its rate; between two, the rate is interpolated
    linearly in time; before the first or after the last, the nearest one's rate is taken.
    Searched from the newest: a position's instant is nearly always the last ATTITUDE's."""
    if not attitudes:
        return None
    before = after = None
    for t, rate in reversed(attitudes):
        if t <= time_boot_ms:
            before = (t, rate)
            break
        after = (t, rate)
    if before is not None and (before[0] == time_boot_ms or after is None):
        return before[1], time_boot_ms - before[0]
    if before is None:
        return after[1], after[0] - time_boot_ms
    (t0, r0), (t1, r1) = before, after
    rate = r0 + (r1 - r0) * (time_boot_ms - t0) / (t1 - t0)
    return rate, min(time_boot_ms - t0, t1 - time_boot_ms)


def boot_to_swarm_s(system_time) -> float | None:
    """SYSTEM_TIME -> swarm time minus boot time, or None while it carries no UTC (ArduPilot
    before GPS time)."""
    if not system_time.time_unix_usec:
        return None
    return system_time.time_unix_usec / 1e6 - system_time.time_boot_ms / 1e3


def wind_en_m_s(wind) -> tuple[float, float] | None:
    """ArduPilot's WIND (``direction``: where it comes from, degrees clockwise from north;
    ``speed`` m/s) -> where the air moves to, East-North m/s; None for non-finite values."""
    if not (math.isfinite(wind.direction) and math.isfinite(wind.speed)):
        return None  # sin(inf) raises
    to = math.radians(wind.direction) + math.pi
    return wind.speed * math.sin(to), wind.speed * math.cos(to)


def telemetry(position, origin: GeoOrigin, boot_to_swarm: float | None, yaw_rate_rad_s: float,
              status: AutopilotStatus | None, wind: tuple[float, float] = (0.0, 0.0)) -> Telemetry:
    """GLOBAL_POSITION_INT, with the yaw rate of its instant, the time offset and the heartbeat -> Telemetry;
    NoTelemetry(reason) when it gives none."""
    if boot_to_swarm is None:
        # a position stamped with boot time would be judged against peers' UTC stamps
        raise NoTelemetry("no_swarm_time")
    if position.lat == 0 and position.lon == 0:
        raise NoTelemetry("no_position")
    east, north, _ = geodetic_to_enu(position.lat / 1e7, position.lon / 1e7, position.alt / 1e3, origin)
    v_north, v_east = position.vx / 100.0, position.vy / 100.0
    ground_speed = math.hypot(v_north, v_east)
    if ground_speed >= SLOW_GROUND_SPEED_M_S:
        phi = math.atan2(v_north, v_east)  # course over ground, CCW from east
    elif position.hdg != UNKNOWN_HEADING_CDEG:
        phi = float(heading_cw_from_north_to_phi(math.radians(position.hdg / 100.0)))
    else:
        raise NoTelemetry("no_heading")
    return Telemetry(
        swarm_time_s=position.time_boot_ms / 1e3 + boot_to_swarm,
        position_m=(float(east), float(north)),
        course_ccw_from_east_rad=phi,
        turn_rate_rad_s=float(yaw_rate_to_turn_rate(yaw_rate_rad_s)),
        ground_speed_m_s=ground_speed,
        mode_name=status.mode_name if status else "UNKNOWN",
        guided=status.guided if status else False,
        wind_en_m_s=wind,
    )


def traffic_report(adsb, origin: GeoOrigin, received_s: float) -> TrafficReport:
    """ADSB_VEHICLE, received at swarm time ``received_s`` -> TrafficReport; NoTraffic(reason) for
    one to drop (docs/mavlink.md "Traffic"). Each field is read only where its ADSB_FLAGS bit says
    it is valid; the altitude as above mean sea level whatever ``altitude_type`` says, as ArduPilot
    reads it."""
    if not 0 < adsb.ICAO_address <= MAX_ICAO_ADDRESS:
        raise NoTraffic("traffic_address")
    if not adsb.flags & mavlink.ADSB_FLAGS_VALID_COORDS:
        raise NoTraffic("traffic_no_position")
    lat, lon = adsb.lat / 1e7, adsb.lon / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (adsb.lat == 0 and adsb.lon == 0):
        raise NoTraffic("traffic_position")
    east, north, _ = geodetic_to_enu(lat, lon, origin.alt_m, origin)
    if not max(abs(east), abs(north)) <= MAX_ABS_COORDINATE_M:  # far beyond any swarm, or not a number
        raise NoTraffic("traffic_position")
    velocity = None
    if adsb.flags & _TRAFFIC_VELOCITY == _TRAFFIC_VELOCITY:
        course = math.radians(adsb.heading / 100.0)  # clockwise from north
        speed = adsb.hor_velocity / 100.0
        velocity = (speed * math.sin(course), speed * math.cos(course))
    return TrafficReport(
        icao_address=int(adsb.ICAO_address),
        time_s=received_s - adsb.tslc,
        position_m=(float(east), float(north)),
        altitude_m=adsb.altitude / 1e3 if adsb.flags & mavlink.ADSB_FLAGS_VALID_ALTITUDE else None,
        velocity_en_m_s=velocity,
        climb_m_s=(adsb.ver_velocity / 100.0 if adsb.flags & mavlink.ADSB_FLAGS_VERTICAL_VELOCITY_VALID else None),
        emitter_type=int(adsb.emitter_type),
    )


def guided_target(target, origin: GeoOrigin, boot_to_swarm: float | None) -> GuidedTarget | None:
    """POSITION_TARGET_GLOBAL_INT (ArduPlane: its next_WP_loc, the GUIDED target point in GUIDED)
    -> GuidedTarget; None without a time base or a point. East and North are the point's at the
    origin's altitude, whatever altitude it reports (terrain following, a relative frame): the
    inverse of what ``ArduPlane.guided_target_requests`` sends."""
    if boot_to_swarm is None or (target.lat_int == 0 and target.lon_int == 0):
        return None
    east, north, _ = geodetic_to_enu(target.lat_int / 1e7, target.lon_int / 1e7, origin.alt_m, origin)
    return GuidedTarget(target.time_boot_ms / 1e3 + boot_to_swarm, (float(east), float(north)))


def operator_command(msg, system_id: int, component_id: int) -> OperatorCommand | None:
    """A COMMAND_LONG addressed to the agent (its system and component) -> OperatorCommand.

    DO_GUIDED_MASTER (221) names who commands GUIDED: p1 = system id, p2 = component id. The
    agent's own ids hand GUIDED back to it; any other ids take it over."""
    if msg.target_system not in (0, system_id) or msg.target_component != component_id:
        return None
    if msg.command != mavlink.MAV_CMD_DO_GUIDED_MASTER:
        intent = Intent.UNSUPPORTED
    elif (msg.param1, msg.param2) == (system_id, component_id):
        intent = Intent.HAND_BACK
    else:
        intent = Intent.TAKE_OVER
    return OperatorCommand(intent, msg.command, msg.get_srcSystem(), msg.get_srcComponent())


def is_autopilot_heartbeat(heartbeat) -> bool:
    """The autopilot's own (component 1), not a ground station's relayed with its system id."""
    return heartbeat.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1 and heartbeat.type != mavlink.MAV_TYPE_GCS


def ack_is_for(ack, component_id: int) -> bool:
    """A COMMAND_ACK for us (or broadcast), not for a ground station on a shared link."""
    return ack.target_component in (0, component_id)


def refusals(results: list[int]) -> list[int]:
    """The answers that refuse: anything but ACCEPTED and IN_PROGRESS."""
    return [r for r in results if r not in _NOT_REFUSALS]


def accepted(result: int) -> bool:
    return result == mavlink.MAV_RESULT_ACCEPTED


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else str(command)


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry else str(result)


def describe(request: CommandRequest) -> str:
    """The command with all its parameters, e.g. ``SET_MESSAGE_INTERVAL (33, 50000)``."""
    label = f" {request.label}" if request.label else ""
    return f"{command_name(request.command)}{label} ({', '.join(f'{x:g}' for x in request.params)})"


# --- encoding ------------------------------------------------------------------------------


def padded(params: tuple[float, ...]) -> list[float]:
    """A command's parameters, the ones not given zero."""
    if len(params) > COMMAND_PARAMS:
        raise ValueError(f"a command has {COMMAND_PARAMS} parameters, got {len(params)}")
    return [float(p) for p in params] + [0.0] * (COMMAND_PARAMS - len(params))


def command_message(request: CommandRequest, target_system: int, confirmation: int = 0):
    """COMMAND_LONG (with ``confirmation``, the try number), or COMMAND_INT in the request's frame."""
    p = padded(request.params)
    target = (target_system, mavlink.MAV_COMP_ID_AUTOPILOT1)
    if request.frame is None:
        return mavlink.MAVLink_command_long_message(*target, request.command, confirmation, *p)
    return mavlink.MAVLink_command_int_message(*target, request.frame, request.command, 0, 0,
                                               p[0], p[1], p[2], p[3], int(p[4]), int(p[5]), p[6])


def param_request_read(name: str, target_system: int):
    """PARAM_REQUEST_READ of one parameter by name (index -1) from the autopilot."""
    return mavlink.MAVLink_param_request_read_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                                      name.encode("ascii"), -1)


def param_name(param_value) -> str:
    """A PARAM_VALUE's name (pymavlink gives str or bytes, NUL-padded to 16)."""
    raw = param_value.param_id
    return (raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw).rstrip("\x00")


def stream_requests(rate_hz: float) -> tuple[CommandRequest, ...]:
    """SET_MESSAGE_INTERVAL: position, attitude and the GUIDED target at ``rate_hz`` (the target
    with every position keeps short the time in which a ground station's go-to could land
    unseen before the agent's next reposition), the clock and the wind at 1 Hz."""
    interval_us = 1e6 / rate_hz
    return tuple(
        CommandRequest(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval))
        for msg_id, interval in (
            (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, interval_us),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us),
            (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, interval_us),
            (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6),
            (mavlink.MAVLINK_MSG_ID_WIND, 1e6),
        )
    )


_RESULTS = {Answer.ACCEPTED: mavlink.MAV_RESULT_ACCEPTED, Answer.REJECTED: mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
            Answer.UNSUPPORTED: mavlink.MAV_RESULT_UNSUPPORTED}


def command_ack(command: OperatorCommand, answer: Answer):
    """The agent's COMMAND_ACK to whoever sent ``command``."""
    return mavlink.MAVLink_command_ack_message(command.command, _RESULTS[answer], 0, 0, command.source_system,
                                               command.source_component)


def companion_heartbeat(status: CompanionStatus):
    """HEARTBEAT as the aircraft's companion computer (MAVLink's heartbeat protocol: every
    component, 1 Hz; ground stations and routers see the agent by it)."""
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                             COMPANION_STATES[status], 3)


def alert_text(text: str):
    """STATUSTEXT of severity WARNING from the companion: the autopilot routes it to its ground
    station links as it routes any broadcast message. Longer than 50 bytes is cut."""
    return mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, text.encode("ascii", "replace")[:50])


# --- the mission protocol (download) ---------------------------------------------------------


def mission_request_list(target_system: int):
    """MISSION_REQUEST_LIST of the mission (MAV_MISSION_TYPE_MISSION): answered with MISSION_COUNT."""
    return mavlink.MAVLink_mission_request_list_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                                        mavlink.MAV_MISSION_TYPE_MISSION)


def mission_request_int(target_system: int, seq: int):
    """MISSION_REQUEST_INT of item ``seq``: answered with MISSION_ITEM_INT (or a MISSION_ACK error)."""
    return mavlink.MAVLink_mission_request_int_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, seq,
                                                       mavlink.MAV_MISSION_TYPE_MISSION)


def mission_ack(target_system: int):
    """MISSION_ACK ACCEPTED: the download is over."""
    return mavlink.MAVLink_mission_ack_message(target_system, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                               mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)


def is_mission_answer_for(msg, component_id: int) -> bool:
    """A MISSION_COUNT, MISSION_ITEM_INT or MISSION_ACK of the mission addressed to us (or to
    anyone), not one a ground station downloading on a shared link asked for."""
    return msg.target_component in (0, component_id) and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION


def mission_item(msg) -> MissionItem:
    """MISSION_ITEM_INT -> MissionItem (latitude and longitude from 1e-7 degrees)."""
    return MissionItem(msg.seq, msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4),
                       msg.x * 1e-7, msg.y * 1e-7, msg.z, f"item {msg.seq}")


def mission_result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"
