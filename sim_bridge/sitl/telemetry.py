"""What the vehicle reports: the nav snapshot of one instant and every message built from it.

:func:`snapshot` takes the :class:`Nav` of the aircraft as flown; :func:`build` makes one
message from it (HEARTBEAT, AUTOPILOT_VERSION, HOME_POSITION and the streamed telemetry), so
that every message of one step reports the same instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.flight import GUIDED_LIKE, MANUAL_LIKE, Flight
from sim_bridge.sitl.transport import mavlink
from swarm_agent.core.frames import enu_to_geodetic, geodetic_to_enu

_FLIGHT_SW_VERSION = (4 << 24) | (6 << 16) | (3 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL  # what it stands in for
_CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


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
    sysid: int
    mode: int  # ArduPlane custom_mode
    armed: bool
    gps_fix: bool  # a 3D fix, and UTC with it (a ground start waits for it, flight.py)
    ekf_ready: bool
    prearm_ok: bool
    target: tuple[float, float, float] | None  # lat, lon, alt AMSL of what it flies to (None in MANUAL)
    wind_en_m_s: tuple[float, float]  # where the air moves to


def snapshot(flight: Flight, clock: SimClock) -> Nav:
    """The aircraft as it is reported, stamped with the time of the state it reports: inside a
    step the state is already integrated to the step's end while the clock still reads its start."""
    s, c, p = flight.state, flight.config, flight.mparams
    lat, lon = geodetic_position(flight)
    ve, vn = s.ground_velocity_en(p)
    target_deg = flight.target_point_deg()
    target = None if target_deg is None else (*target_deg, s.target_alt_m)
    if c.swarm_origin is None:
        x_n, y_e = s.north_m, s.east_m
    else:
        y_e, x_n, _ = geodetic_to_enu(lat, lon, s.alt_m, c.home)
    return Nav(
        boot_ms=clock.boot_ms(s.t_s), unix_us=int((clock.unix_time_s(s.t_s) + c.utc_skew_s(s.t_s)) * 1e6),
        lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=s.alt_m, alt_rel_m=s.alt_m - c.home.alt_m,
        x_north_m=float(x_n), y_east_m=float(y_e), vel_north_m_s=vn, vel_east_m_s=ve,
        vel_down_m_s=-s.climb_m_s, heading_rad=s.heading_rad, course_rad=s.course_rad(p),
        bank_rad=s.bank_rad, roll_rate_rad_s=s.roll_rate_rad_s, yaw_rate_rad_s=s.yaw_rate_rad_s,
        airspeed_m_s=s.airspeed_m_s, groundspeed_m_s=math.hypot(ve, vn),
        home_lat_deg=c.home.lat_deg, home_lon_deg=c.home.lon_deg, home_alt_m=c.home.alt_m,
        sysid=flight.sysid, mode=flight.mode, armed=flight.armed,
        gps_fix=flight.gps_fix(), ekf_ready=flight.ekf_ready(), prearm_ok=flight.prearm_ok(), target=target,
        wind_en_m_s=(p.wind_east_m_s, p.wind_north_m_s))


def geodetic_position(flight: Flight) -> tuple[float, float]:
    """(lat_deg, lon_deg) of the aircraft, from its place in the frame of ``frame_origin``: all
    that the ground truth needs of ``snapshot``, which it would otherwise build as often again."""
    s, origin = flight.state, flight.config.frame_origin
    lat, lon, _ = enu_to_geodetic(s.east_m, s.north_m, s.alt_m - origin.alt_m, origin)
    return lat, lon


def _cdeg(angle_rad: float) -> int:
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000


def build(mav: mavlink.MAVLink, msg_id: int, nav: Nav):
    """The telemetry message ``msg_id`` for ``nav``; None for one this vehicle does not make."""
    builder = _BUILDERS.get(msg_id)
    return None if builder is None else builder(mav, nav)


def can_build(msg_id: int) -> bool:
    return msg_id in _BUILDERS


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


_TARGET_POSITION_ONLY = 0xFFF8  # ArduPlane's type mask: every field but x, y, z ignored


def _position_target_global_int(mav, n: Nav):
    if n.target is None:
        return None
    lat, lon, alt = n.target
    return mav.position_target_global_int_encode(n.boot_ms, mavlink.MAV_FRAME_GLOBAL, _TARGET_POSITION_ONLY,
                                                 int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                                                 0, 0, 0, 0, 0, 0, 0, 0)


def _wind(mav, n: Nav):
    """ArduPilot's WIND: where it comes from (degrees clockwise from north) and its speed; the
    true wind here, the firmware's is its estimate."""
    east, north = n.wind_en_m_s
    return mav.wind_encode(math.degrees(math.atan2(-east, -north)) % 360.0, math.hypot(east, north), 0.0)


def _gps_raw_int(mav, n: Nav):
    return mav.gps_raw_int_encode(
        n.unix_us, mavlink.GPS_FIX_TYPE_3D_FIX if n.gps_fix else mavlink.GPS_FIX_TYPE_NO_FIX, int(round(n.lat_deg * 1e7)),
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
    present = _SENSORS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    health = present if n.prearm_ok else _SENSORS & ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
    return mav.sys_status_encode(present, present, health, 100, 12600, 1000, 90, 0, 0, 0, 0, 0, 0)


_EKF_READY = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
              | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS
              | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)


def _ekf_status_report(mav, n: Nav):
    flags = _EKF_READY if n.ekf_ready else mavlink.EKF_ATTITUDE
    return mav.ekf_status_report_encode(flags, 0.1, 0.1, 0.1, 0.1, 0.0)


def _battery_status(mav, n: Nav):
    cells = [4200, 4200, 4200] + [65535] * 7
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                     2500, cells, 1000, -1, -1, 90)


def _system_time(mav, n: Nav):
    # ArduPilot sends UTC only once its GPS has time
    return mav.system_time_encode(n.unix_us if n.gps_fix else 0, n.boot_ms)


def _heartbeat(mav, n: Nav):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if n.mode in GUIDED_LIKE:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if n.mode not in MANUAL_LIKE:
        base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if n.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if n.armed else mavlink.MAV_STATE_STANDBY
    return mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                base, n.mode, status)


def _autopilot_version(mav, n: Nav):
    return mav.autopilot_version_encode(
        _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, n.sysid)


def _home_position(mav, n: Nav):
    return mav.home_position_encode(
        int(round(n.home_lat_deg * 1e7)), int(round(n.home_lon_deg * 1e7)),
        int(round(n.home_alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, n.unix_us)


_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: _position_target_global_int,
    mavlink.MAVLINK_MSG_ID_WIND: _wind,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: _ekf_status_report,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
}
