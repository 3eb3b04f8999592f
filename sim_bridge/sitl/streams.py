"""Telemetry streams: which messages are sent, how often (in simulated time), and their content.

Rates follow ArduPilot: REQUEST_DATA_STREAM sets a group's rate, SET_MESSAGE_INTERVAL one
message's interval. Every default stream runs at 1 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.sitl.transport import mavlink

MAX_RATE_HZ = 50.0

DEFAULT_STREAMS = (
    mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
)

STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                                              mavlink.MAVLINK_MSG_ID_GPS_RAW_INT),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                                     mavlink.MAVLINK_MSG_ID_BATTERY_STATUS),
}
# HOME_POSITION and HEARTBEAT belong to no group: only SET_MESSAGE_INTERVAL changes them, so a
# REQUEST_DATA_STREAM(ALL, 0) does not make ground stations lose them.
ALL_GROUP_MESSAGES = tuple(m for ids in STREAM_GROUPS.values() for m in ids)


@dataclass(frozen=True)
class Nav:
    """Everything the telemetry builders need, at one simulated instant."""

    boot_ms: int
    unix_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    alt_rel_m: float
    x_north_m: float  # relative to home (LOCAL_POSITION_NED)
    y_east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float
    heading_rad: float  # CW from north, [0, 2pi)
    course_rad: float
    bank_rad: float
    roll_rate_rad_s: float
    yaw_rate_rad_s: float  # heading rate, positive turning right
    airspeed_m_s: float
    groundspeed_m_s: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    armed: bool


class StreamScheduler:
    """Per-message intervals in simulated seconds and when each is next due.

    A stream is phase-locked: it is due at ``(k + phase_fraction) * interval``. Vehicles given
    different phases (``phase_for_sysid``) spread their telemetry over the period, as separate
    autopilots do, instead of waking every agent of a simulated swarm in the same instant.
    """

    def __init__(self, phase_fraction: float = 0.0) -> None:
        if not 0.0 <= phase_fraction < 1.0:
            raise ValueError(f"phase_fraction must be in [0, 1), got {phase_fraction}")
        self.phase_fraction = phase_fraction
        self.interval_s: dict[int, float] = {m: 1.0 for m in DEFAULT_STREAMS}
        self.next_due_s: dict[int, float] = {m: 0.0 for m in DEFAULT_STREAMS}

    def _first_due(self, interval_s: float, now_s: float) -> float:
        phase = self.phase_fraction * interval_s
        return now_s + (phase - now_s) % interval_s

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """None stops the message; otherwise it is sent every interval_s (clamped to MAX_RATE_HZ)."""
        if interval_s is None:
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
            return
        self.interval_s[msg_id] = iv = max(interval_s, 1.0 / MAX_RATE_HZ)
        self.next_due_s[msg_id] = self._first_due(iv, now_s)

    def set_default(self, msg_id: int, now_s: float) -> None:
        if msg_id in DEFAULT_STREAMS:
            self.set_interval(msg_id, 1.0, now_s)
        else:
            self.set_interval(msg_id, None, now_s)

    def set_group_rate(self, group: int, rate_hz: float, now_s: float) -> bool:
        """REQUEST_DATA_STREAM; returns False for a group this vehicle has no messages in."""
        ids = ALL_GROUP_MESSAGES if group == mavlink.MAV_DATA_STREAM_ALL else STREAM_GROUPS.get(group)
        if ids is None:
            return False
        for msg_id in ids:
            self.set_interval(msg_id, 1.0 / rate_hz if rate_hz > 0 else None, now_s)
        return True

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 when off."""
        iv = self.interval_s.get(msg_id)
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, now_s: float) -> list[int]:
        """Messages due at now_s; schedules their next sending."""
        out = []
        for msg_id, due in self.next_due_s.items():
            if now_s + 1e-9 >= due:
                out.append(msg_id)
                iv = self.interval_s[msg_id]
                nxt = due + iv
                self.next_due_s[msg_id] = nxt if nxt > now_s else now_s + iv
        return out


def phase_for_sysid(sysid: int) -> float:
    """Golden-ratio spacing: any number of consecutive ids lands spread evenly over [0, 1)."""
    return (sysid * 0.6180339887498949) % 1.0


def _cdeg(angle_rad: float) -> int:
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000


def build(mav: mavlink.MAVLink, msg_id: int, nav: Nav):
    """The telemetry message ``msg_id`` for ``nav``; None for one this vehicle does not make."""
    builder = _BUILDERS.get(msg_id)
    return None if builder is None else builder(mav, nav)


def _global_position_int(mav, n: Nav):
    return mav.global_position_int_encode(
        n.boot_ms, int(round(n.lat_deg * 1e7)), int(round(n.lon_deg * 1e7)),
        int(round(n.alt_amsl_m * 1000)), int(round(n.alt_rel_m * 1000)),
        int(round(n.vel_north_m_s * 100)), int(round(n.vel_east_m_s * 100)),
        int(round(n.vel_down_m_s * 100)), _cdeg(n.heading_rad))


def _local_position_ned(mav, n: Nav):
    return mav.local_position_ned_encode(n.boot_ms, n.x_north_m, n.y_east_m, -n.alt_rel_m,
                                         n.vel_north_m_s, n.vel_east_m_s, n.vel_down_m_s)


def _attitude(mav, n: Nav):
    yaw = n.heading_rad if n.heading_rad < math.pi else n.heading_rad - 2.0 * math.pi
    # body rates of a level coordinated turn
    return mav.attitude_encode(n.boot_ms, n.bank_rad, 0.0, yaw, n.roll_rate_rad_s,
                               n.yaw_rate_rad_s * math.sin(n.bank_rad),
                               n.yaw_rate_rad_s * math.cos(n.bank_rad))


def _vfr_hud(mav, n: Nav):
    return mav.vfr_hud_encode(n.airspeed_m_s, n.groundspeed_m_s,
                              int(round(math.degrees(n.heading_rad))) % 360,
                              50 if n.armed else 0, n.alt_amsl_m, -n.vel_down_m_s)


def _gps_raw_int(mav, n: Nav):
    return mav.gps_raw_int_encode(
        n.unix_us, mavlink.GPS_FIX_TYPE_3D_FIX, int(round(n.lat_deg * 1e7)),
        int(round(n.lon_deg * 1e7)), int(round(n.alt_amsl_m * 1000)), 80, 120,
        int(round(n.groundspeed_m_s * 100)), _cdeg(n.course_rad), 12)


_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
            | mavlink.MAV_SYS_STATUS_AHRS)


def _sys_status(mav, n: Nav):
    return mav.sys_status_encode(_SENSORS, _SENSORS, _SENSORS, 100, 12600, 1000, 90, 0, 0, 0, 0, 0, 0)


def _battery_status(mav, n: Nav):
    cells = [4200, 4200, 4200] + [65535] * 7
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                     2500, cells, 1000, -1, -1, 90)


def _system_time(mav, n: Nav):
    return mav.system_time_encode(n.unix_us, n.boot_ms)


def home_position(mav, n: Nav):
    return mav.home_position_encode(
        int(round(n.home_lat_deg * 1e7)), int(round(n.home_lon_deg * 1e7)),
        int(round(n.home_alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, n.unix_us)


_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: home_position,
}
