"""COMMAND_LONG / COMMAND_INT handling: one handler per MAV_CMD, each returning a MAV_RESULT.

Result codes follow ArduPlane: ACCEPTED, DENIED for invalid parameters (also NaN/inf), FAILED
when the command is valid but cannot be done now (e.g. not in GUIDED), UNSUPPORTED for commands
this vehicle does not know. COMMAND_LONG is converted to the COMMAND_INT form first, as
ArduPilot does, so both messages reach the same handlers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_bridge.sitl import streams, telemetry
from sim_bridge.sitl.handler_context import HandlerContext
from sim_bridge.sitl.transport import mavlink
from swarm_agent.autopilots import arduplane


ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

_FORCE_MAGIC = 21196  # ArduPilot's "force" value for arm/disarm param2


@dataclass(frozen=True)
class Command:
    """A command in COMMAND_INT form: x/y are degE7 (or raw values), z is a float."""

    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int | float
    y: int | float
    z: float
    frame: int
    is_int: bool

    @classmethod
    def from_long(cls, m) -> "Command":
        def to_e7(v: float) -> float:
            return v * 1e7 if math.isfinite(v) else v
        return cls(m.command, m.param1, m.param2, m.param3, m.param4, to_e7(m.param5),
                   to_e7(m.param6), m.param7, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, False)

    @classmethod
    def from_int(cls, m) -> "Command":
        return cls(m.command, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z, m.frame, True)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _is_integer(v: float) -> bool:
    return math.isfinite(v) and float(v).is_integer()


def _arm_disarm(v: HandlerContext, c: Command) -> int:
    if not _finite(c.param1, c.param2):
        return DENIED
    if c.param1 == 1.0:
        return ACCEPTED if v.flight.set_armed(True) else FAILED
    if c.param1 == 0.0:
        v.flight.set_armed(False)
        return ACCEPTED
    return DENIED


def _do_set_mode(v: HandlerContext, c: Command) -> int:
    if not (_is_integer(c.param1) and _is_integer(c.param2)):
        return DENIED
    if not int(c.param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or not 0 <= c.param2 < 2**32:
        return DENIED  # a custom_mode is a uint32; a valid but unknown mode number is FAILED
    return ACCEPTED if v.flight.set_mode(int(c.param2), "GCS command") else FAILED


def _guided_change_heading(v: HandlerContext, c: Command) -> int:
    # ArduPlane's order: the mode (FAILED), the heading range, the heading type (as an integer)
    if not v.flight.in_guided():
        return FAILED
    if not _finite(c.param1, c.param2, c.param3):
        return DENIED
    if not 0.0 <= c.param2 < 360.0:
        return DENIED
    if int(c.param1) not in (mavlink.HEADING_TYPE_COURSE_OVER_GROUND, mavlink.HEADING_TYPE_HEADING):
        return DENIED
    v.flight.guided_heading(math.radians(c.param2), max(c.param3, 0.05),
                            use_course=int(c.param1) == mavlink.HEADING_TYPE_COURSE_OVER_GROUND)
    return ACCEPTED


def _guided_change_speed(v: HandlerContext, c: Command) -> int:
    # ArduPlane's order: the mode (FAILED), the speed type (as an integer), the airspeed range
    if not v.flight.in_guided():
        return FAILED
    if not _finite(c.param1, c.param2):
        return DENIED
    if int(c.param1) != mavlink.SPEED_TYPE_AIRSPEED:
        return DENIED
    return _set_airspeed(v, c.param2)


def _set_airspeed(v: HandlerContext, airspeed_m_s: float) -> int:
    """A target airspeed within the autopilot's range (DENIED outside it)."""
    lo, hi = v.flight.airspeed_range()
    if not lo <= airspeed_m_s <= hi:
        return DENIED
    v.flight.set_target_airspeed(airspeed_m_s)
    return ACCEPTED


def alt_amsl(v: HandlerContext, frame: int, z: float) -> float | None:
    """An altitude in a global frame above mean sea level (None: a frame not taken)."""
    if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
        return z
    if frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        return v.config.home.alt_m + z
    return None


def _guided_change_altitude(v: HandlerContext, c: Command) -> int:
    # ArduPlane's order: the mode (FAILED), z (0 and -1 refused), the frame; param3's magnitude
    # is the climb rate (0: as fast as it can)
    if not v.flight.in_guided():
        return FAILED
    if not _finite(c.param3, c.z) or c.z in (0.0, -1.0):
        return DENIED
    alt = alt_amsl(v, c.frame, c.z)
    if alt is None:
        return DENIED
    v.flight.set_target_alt(alt, climb_rate_m_s=abs(c.param3))
    return ACCEPTED


def _do_change_speed(v: HandlerContext, c: Command) -> int:
    if not _finite(c.param1, c.param2):
        return DENIED
    if c.param1 not in (mavlink.SPEED_TYPE_AIRSPEED, mavlink.SPEED_TYPE_GROUNDSPEED):
        return DENIED
    if c.param2 in (-1.0, -2.0):  # "no change" / "default"
        if c.param2 == -2.0:
            v.flight.set_target_airspeed(v.params.value("AIRSPEED_CRUISE"))
        return ACCEPTED
    return _set_airspeed(v, c.param2)


def _do_reposition(v: HandlerContext, c: Command) -> int:
    if not _finite(c.param2, float(c.x), float(c.y)):
        return DENIED
    lat, lon = float(c.x) / 1e7, float(c.y) / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (lat == 0.0 and lon == 0.0):
        return DENIED
    radius = c.param3 if math.isfinite(c.param3) and c.param3 != 0.0 else None
    alt = None
    if math.isfinite(c.z) and c.z != 0.0:
        alt = alt_amsl(v, c.frame, c.z)
        if alt is None:
            return DENIED
    change_mode = _is_integer(c.param2) and int(c.param2) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    if not change_mode and not v.flight.in_guided():
        return FAILED
    v.flight.reposition(lat, lon, alt, radius)
    return ACCEPTED


def _rtl(v: HandlerContext, c: Command) -> int:
    return ACCEPTED if v.flight.set_mode(arduplane.MODE_NUMBERS["RTL"], "GCS command") else FAILED


def _loiter_unlim(v: HandlerContext, c: Command) -> int:
    return ACCEPTED if v.flight.set_mode(arduplane.MODE_NUMBERS["LOITER"], "GCS command") else FAILED


def _get_home_position(v: HandlerContext, c: Command) -> int:
    v.after_ack(lambda: v.send_message_by_id(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
    return ACCEPTED


def _request_autopilot_capabilities(v: HandlerContext, c: Command) -> int:
    if c.param1 != 1.0:
        return DENIED if not math.isfinite(c.param1) else ACCEPTED
    v.after_ack(lambda: v.send_message_by_id(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    return ACCEPTED


def _msg_id(value: float) -> int | None:
    if not _is_integer(value) or not 0 <= value < 2**24:
        return None
    return int(value)


def _request_message(v: HandlerContext, c: Command) -> int:
    msg_id = _msg_id(c.param1)
    if msg_id is None or not telemetry.can_build(msg_id):
        return DENIED
    v.after_ack(lambda: v.send_message_by_id(msg_id))
    return ACCEPTED


def _set_message_interval(v: HandlerContext, c: Command) -> int:
    """As ArduPilot's GCS_MAVLINK::set_message_interval: param2 truncated to whole microseconds
    (−1 off, 0 default, other negatives DENIED), then to whole milliseconds (at least 1, at most
    60 s); an interval under streams.MIN_INTERVAL_MS (faster than 40 Hz) is DENIED and the rate
    it had is kept; a non-zero param3 is DENIED."""
    msg_id = _msg_id(c.param1)
    if (msg_id is None or not telemetry.can_build(msg_id) or not _finite(c.param2, c.param3)
            or c.param3 != 0.0):
        return DENIED
    interval_us = int(max(min(c.param2, 2**31 - 1), -2**31))
    if interval_us == -1:
        v.streams.set_interval(msg_id, None, v.clock.sim_s)
        return ACCEPTED
    if interval_us == 0:
        v.streams.set_default(msg_id, v.clock.sim_s)
        return ACCEPTED
    if interval_us < 0:
        return DENIED
    interval_ms = min(max(interval_us // 1000, 1), 60000)
    if interval_ms < streams.MIN_INTERVAL_MS:
        v.statustext(mavlink.MAV_SEVERITY_INFO,
                     f"Requested rate for message ID {msg_id} too fast. Increase SCHED_LOOP_RATE")
        return DENIED
    v.streams.set_interval(msg_id, interval_ms * 1e-3, v.clock.sim_s)
    return ACCEPTED


def _get_message_interval(v: HandlerContext, c: Command) -> int:
    msg_id = _msg_id(c.param1)
    if msg_id is None or msg_id > 0xFFFF:  # MESSAGE_INTERVAL's id is 16 bits (ArduPilot: DENIED)
        return DENIED
    v.after_ack(lambda: v.send(v.enc.message_interval_encode(msg_id, v.streams.interval_us(msg_id))))
    return ACCEPTED


HANDLERS: dict[int, Callable[[HandlerContext, Command], int]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mavlink.MAV_CMD_DO_SET_MODE: _do_set_mode,
    mavlink.MAV_CMD_GUIDED_CHANGE_HEADING: _guided_change_heading,
    mavlink.MAV_CMD_GUIDED_CHANGE_SPEED: _guided_change_speed,
    mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE: _guided_change_altitude,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: _do_change_speed,
    mavlink.MAV_CMD_DO_REPOSITION: _do_reposition,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: _loiter_unlim,
    mavlink.MAV_CMD_GET_HOME_POSITION: _get_home_position,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_autopilot_capabilities,
    mavlink.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
}


def execute(v: HandlerContext, c: Command) -> int:
    """Run a command; returns the MAV_RESULT for its COMMAND_ACK."""
    handler = HANDLERS.get(c.command)
    if handler is None:
        return UNSUPPORTED
    return handler(v, c)
