"""Frame conversions shared by the agent and the simulator.

Conventions:

* Geodetic positions are WGS-84 latitude/longitude in degrees and altitude in metres.
* The local frame is East-North-Up (ENU) about a swarm origin, in metres.
* ``psi`` is the aviation heading: radians clockwise from north (MAVLink's ``hdg``/``yaw``).
* ``phi`` is the controller's heading: radians counter-clockwise from east, ``phi = pi/2 - psi``.
* ``psi_dot`` (yaw rate) is positive turning right (clockwise seen from above);
  the controller's turn rate ``omega`` is counter-clockwise, ``omega = -psi_dot``.
* Bank is positive right wing down, which turns the aircraft right (``psi_dot > 0``).

All functions accept floats or numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import numpy as np

GRAVITY_M_S2 = 9.80665
TWO_PI = 2.0 * math.pi


# WGS-84
_A_M = 6378137.0
_F = 1.0 / 298.257223563
_B_M = _A_M * (1.0 - _F)
_E2 = _F * (2.0 - _F)  # first eccentricity squared
_EP2 = _E2 / (1.0 - _E2)  # second eccentricity squared
_NP = SimpleNamespace(sin=np.sin, cos=np.cos, tan=np.tan, atan=np.arctan, sqrt=np.sqrt, atan2=np.arctan2,
                      hypot=np.hypot, radians=np.radians, degrees=np.degrees)


def _is_number(value) -> bool:
    return isinstance(value, (int, float))


def _maths(*values):
    """``math`` for plain numbers (the per-message path: ~10x cheaper), numpy for arrays."""
    return math if all(map(_is_number, values)) else _NP


@dataclass(frozen=True)
class GeoOrigin:
    """Origin of a local East-North-Up frame (WGS-84)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    @cached_property
    def _basis(self):
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        return (math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon),
                _geodetic_to_ecef(math, lat, lon, self.alt_m))


# ArduPilot SITL's default home (Canberra Model Aircraft Club): where a scenario without an
# origin, and our SITL without --home, are.
CMAC = GeoOrigin(-35.363261, 149.165230, 584.0)


def _geodetic_to_ecef(m, lat_rad, lon_rad, alt_m):
    sin_lat, cos_lat = m.sin(lat_rad), m.cos(lat_rad)
    n = _A_M / m.sqrt(1.0 - _E2 * sin_lat * sin_lat)  # prime-vertical radius of curvature
    return ((n + alt_m) * cos_lat * m.cos(lon_rad), (n + alt_m) * cos_lat * m.sin(lon_rad),
            (n * (1.0 - _E2) + alt_m) * sin_lat)


def _ecef_to_geodetic(m, x, y, z):
    """Bowring's method, iterated twice: sub-micrometre for altitudes from -10 to +100 km."""
    p = m.hypot(x, y)

    def latitude(beta):  # Bowring's step from a reduced latitude
        sb, cb = m.sin(beta), m.cos(beta)
        return m.atan2(z + _EP2 * _B_M * sb * sb * sb, p - _E2 * _A_M * cb * cb * cb)

    lat = latitude(m.atan2(z, (1.0 - _F) * p))  # first guess of the reduced latitude
    lat = latitude(m.atan2((1.0 - _F) * m.sin(lat), m.cos(lat)))
    sin_lat = m.sin(lat)
    alt = p * m.cos(lat) + z * sin_lat - _A_M * m.sqrt(1.0 - _E2 * sin_lat * sin_lat)
    return lat, m.atan2(y, x), alt


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: GeoOrigin):
    """Geodetic position to (east_m, north_m, up_m) about ``origin`` (exact, through ECEF)."""
    m = _maths(lat_deg, lon_deg, alt_m)
    sl, cl, so, co, (x0, y0, z0) = origin._basis
    x, y, z = _geodetic_to_ecef(m, m.radians(lat_deg), m.radians(lon_deg), alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    t = co * dx + so * dy
    return -so * dx + co * dy, -sl * t + cl * dz, cl * t + sl * dz


def enu_to_geodetic(east_m, north_m, up_m, origin: GeoOrigin):
    """(east_m, north_m, up_m) about ``origin`` to (lat_deg, lon_deg, alt_m)."""
    m = _maths(east_m, north_m, up_m)
    sl, cl, so, co, (x0, y0, z0) = origin._basis
    t = -sl * north_m + cl * up_m
    x = x0 - so * east_m + co * t
    y = y0 + co * east_m + so * t
    z = z0 + cl * north_m + sl * up_m
    lat, lon, alt = _ecef_to_geodetic(m, x, y, z)
    return m.degrees(lat), m.degrees(lon), alt


def horizontal_to_geodetic(east_m: float, north_m: float, alt_m: float, origin: GeoOrigin) -> tuple[float, float]:
    """(lat_deg, lon_deg) of the point at geodetic altitude ``alt_m`` whose East and North
    about ``origin`` are ``east_m``, ``north_m``: the inverse of ``geodetic_to_enu``'s first two
    coordinates at that altitude. ENU's up leaves the vertical by the angle d/R a distance d
    from the origin, so a point at up = alt_m - origin.alt_m lies d^2/2R higher (25 m at 18 km)
    and d/R of that away; each pass takes the up the altitude needs, the error shrinking by
    (d/R)^2: four passes leave under a micrometre within 200 km."""
    up = alt_m - origin.alt_m
    for _ in range(4):
        lat, lon, alt = enu_to_geodetic(east_m, north_m, up, origin)
        up += alt_m - alt
    return lat, lon


def wrap_pi(angle_rad):
    """Wrap an angle into (-pi, pi] (the controller's convention: +pi, never -pi)."""
    if _is_number(angle_rad):  # Python's %, the same bits as wrapped_pi's, without numpy's overhead
        return math.pi - (math.pi - angle_rad) % TWO_PI
    return wrapped_pi(np.asarray(angle_rad, dtype=float))


def wrapped_pi(angle_rad):
    """``wrap_pi`` of a float or a float array, in arithmetic alone (which numba compiles too): fmod
    into (-2 pi, 2 pi), then into [0, 2 pi) as Python's % does it, bit for bit (numba's % costs
    twice as much)."""
    remainder = np.fmod(math.pi - angle_rad, TWO_PI)
    return math.pi - (remainder + TWO_PI * (remainder < 0.0))


def wrap_2pi(angle_rad):
    """Wrap an angle to [0, 2*pi)."""
    if _is_number(angle_rad):
        wrapped = angle_rad % TWO_PI
        return wrapped - TWO_PI if wrapped >= TWO_PI else wrapped
    wrapped = np.mod(np.asarray(angle_rad, dtype=float), TWO_PI)
    # np.mod of a tiny negative number can round to exactly 2*pi
    return wrapped - TWO_PI * (wrapped >= TWO_PI)


def _number_or_array(value):
    return value if _is_number(value) else np.asarray(value, dtype=float)


def heading_cw_from_north_to_phi(psi_rad):
    """Aviation heading psi (CW from north) to controller heading phi (CCW from east), in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - _number_or_array(psi_rad))


def phi_to_heading_cw_from_north(phi_rad):
    """Controller heading phi (CCW from east) to aviation heading psi (CW from north), in [0, 2*pi)."""
    return wrap_2pi(math.pi / 2.0 - _number_or_array(phi_rad))


def yaw_rate_to_turn_rate(psi_dot_rad_s):
    """Yaw rate (positive turning right) to controller turn rate omega (positive CCW)."""
    return -_number_or_array(psi_dot_rad_s)


def turn_rate_to_yaw_rate(omega_rad_s):
    """Controller turn rate omega (positive CCW) to yaw rate (positive turning right)."""
    return -_number_or_array(omega_rad_s)


# ``turn_efficiency`` (eta) below: the airframe's turn rate at a bank over the coordinated turn's,
# g*tan(bank)/V. 1 is the ideal coordinated turn; ArduPlane's SITL 'plane' model turns at 0.72
# of it (benchmarks/calibrate_flight_model.py measures an airframe's).

def yaw_rate_for_bank(bank_rad, airspeed_m_s, turn_efficiency=1.0):
    """Yaw rate eta*g*tan(bank)/V (positive bank = right turn)."""
    m = _maths(bank_rad, airspeed_m_s)
    return turn_efficiency * GRAVITY_M_S2 * m.tan(bank_rad) / _number_or_array(airspeed_m_s)


def turn_rate_for_bank(bank_rad, airspeed_m_s, turn_efficiency=1.0):
    """Controller turn rate omega = -eta*g*tan(bank)/V."""
    return -yaw_rate_for_bank(bank_rad, airspeed_m_s, turn_efficiency)


def bank_for_yaw_rate(psi_dot_rad_s, airspeed_m_s, turn_efficiency=1.0):
    """Bank angle for yaw rate psi_dot: atan(psi_dot*V/(eta*g))."""
    m = _maths(psi_dot_rad_s, airspeed_m_s)
    return m.atan(_number_or_array(psi_dot_rad_s) * airspeed_m_s / (turn_efficiency * GRAVITY_M_S2))


def bank_for_turn_rate(turn_rate_rad_s, airspeed_m_s, turn_efficiency=1.0):
    """Bank angle for controller turn rate omega: atan(-omega*V/(eta*g))."""
    return bank_for_yaw_rate(-_number_or_array(turn_rate_rad_s), airspeed_m_s, turn_efficiency)


SLOW_GROUND_SPEED_M_S = 1.0  # below this the course is noise: the heading says where it points
MIN_COS_CRAB = 0.5  # a crab beyond 60 deg (a wind of 0.87 of the airspeed): the bank is taken at 60 deg


def bank_for_course_rate(course_rate_rad_s: float, ground_velocity_en_m_s: tuple[float, float],
                         wind_en_m_s: tuple[float, float], turn_efficiency: float = 1.0) -> float:
    """Bank for a course (ground track) rate omega in a steady wind ``w``. The air velocity
    a = v_g - w turns at the coordinated rate omega_a = -eta g tan(bank)/|a|; the ground velocity
    turns with it, so the course turns at omega = omega_a |a| cos(chi - theta_a) / |v_g| (chi the
    course, theta_a the air velocity's direction), and
    ``bank = atan(-omega |v_g| / (eta g cos(chi - theta_a)))``: the airspeed cancels. Without
    wind it is ``bank_for_turn_rate`` at the ground speed."""
    ge, gn = ground_velocity_en_m_s
    ae, an = ge - wind_en_m_s[0], gn - wind_en_m_s[1]
    ground_speed, airspeed = math.hypot(ge, gn), math.hypot(ae, an)
    cos_crab = (ge * ae + gn * an) / (ground_speed * airspeed)
    return math.atan(-course_rate_rad_s * ground_speed / (turn_efficiency * GRAVITY_M_S2 * max(cos_crab, MIN_COS_CRAB)))


def max_turn_rate_for_bank_limit(bank_limit_rad, airspeed_m_s, turn_efficiency=1.0):
    """Largest |omega| a bank limit allows at an airspeed."""
    return yaw_rate_for_bank(bank_limit_rad, airspeed_m_s, turn_efficiency)


def stall_prevention_bank_limit_rad(airspeed_m_s: float, airspeed_min_m_s: float) -> float:
    """The bank ArduPlane's stall prevention allows at an airspeed: a turn's load factor
    1/cos(bank) kept within (V / V_min)^2, the lift the wing has to spare; 0 at or below V_min."""
    if airspeed_m_s <= airspeed_min_m_s:
        return 0.0
    return math.acos((airspeed_min_m_s / airspeed_m_s) ** 2)


def turn_radius_for_bank(bank_rad, airspeed_m_s, turn_efficiency=1.0):
    """Turn radius V^2/(eta*g*tan|bank|) in metres."""
    return _number_or_array(airspeed_m_s) ** 2 / abs(yaw_rate_for_bank(bank_rad, 1.0, turn_efficiency))


def velocity_en_from_heading(psi_rad, speed_m_s):
    """East and north velocity components of motion along heading psi (CW from north)."""
    m = _maths(psi_rad, speed_m_s)
    return speed_m_s * m.sin(psi_rad), speed_m_s * m.cos(psi_rad)


def course_cw_from_north(vel_east_m_s, vel_north_m_s):
    """Course over ground (CW from north) in [0, 2*pi) from East/North velocity."""
    return wrap_2pi(_maths(vel_east_m_s, vel_north_m_s).atan2(vel_east_m_s, vel_north_m_s))