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

import numpy as np
import pymap3d

GRAVITY_M_S2 = 9.80665
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class GeoOrigin:
    """Origin of a local East-North-Up frame (WGS-84)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: GeoOrigin):
    """Geodetic position to (east_m, north_m, up_m) about ``origin``."""
    return pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m)


def enu_to_geodetic(east_m, north_m, up_m, origin: GeoOrigin):
    """(east_m, north_m, up_m) about ``origin`` to (lat_deg, lon_deg, alt_m)."""
    return pymap3d.enu2geodetic(east_m, north_m, up_m, origin.lat_deg, origin.lon_deg, origin.alt_m)


def wrap_pi(angle_rad):
    """Wrap an angle into (-pi, pi] (the controller's convention: +pi, never -pi)."""
    return math.pi - (math.pi - np.asarray(angle_rad, dtype=float)) % TWO_PI


def wrap_2pi(angle_rad):
    """Wrap an angle to [0, 2*pi)."""
    wrapped = np.mod(np.asarray(angle_rad, dtype=float), TWO_PI)
    # np.mod of a tiny negative number can round to exactly 2*pi
    return wrapped - TWO_PI * (wrapped >= TWO_PI)


def heading_cw_from_north_to_phi(psi_rad):
    """Aviation heading psi (CW from north) to controller heading phi (CCW from east), in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - np.asarray(psi_rad, dtype=float))


def phi_to_heading_cw_from_north(phi_rad):
    """Controller heading phi (CCW from east) to aviation heading psi (CW from north), in [0, 2*pi)."""
    return wrap_2pi(math.pi / 2.0 - np.asarray(phi_rad, dtype=float))


def yaw_rate_to_turn_rate(psi_dot_rad_s):
    """Yaw rate (positive turning right) to controller turn rate omega (positive CCW)."""
    return -np.asarray(psi_dot_rad_s, dtype=float)


def turn_rate_to_yaw_rate(omega_rad_s):
    """Controller turn rate omega (positive CCW) to yaw rate (positive turning right)."""
    return -np.asarray(omega_rad_s, dtype=float)


def yaw_rate_for_bank(bank_rad, airspeed_m_s):
    """Coordinated-turn yaw rate g*tan(bank)/V (positive bank = right turn)."""
    return GRAVITY_M_S2 * np.tan(bank_rad) / np.asarray(airspeed_m_s, dtype=float)


def turn_rate_for_bank(bank_rad, airspeed_m_s):
    """Controller turn rate omega = -g*tan(bank)/V for a coordinated turn."""
    return -yaw_rate_for_bank(bank_rad, airspeed_m_s)


def bank_for_turn_rate(turn_rate_rad_s, airspeed_m_s):
    """Bank angle for a coordinated turn at controller turn rate omega: atan(-omega*V/g)."""
    return np.arctan(-np.asarray(turn_rate_rad_s, dtype=float) * airspeed_m_s / GRAVITY_M_S2)


def bank_for_yaw_rate(psi_dot_rad_s, airspeed_m_s):
    """Bank angle for a coordinated turn at yaw rate psi_dot: atan(psi_dot*V/g)."""
    return np.arctan(np.asarray(psi_dot_rad_s, dtype=float) * airspeed_m_s / GRAVITY_M_S2)


def max_turn_rate_for_bank_limit(bank_limit_rad, airspeed_m_s):
    """Largest |omega| a bank limit allows at an airspeed."""
    return GRAVITY_M_S2 * np.tan(bank_limit_rad) / np.asarray(airspeed_m_s, dtype=float)


def turn_radius_for_bank(bank_rad, airspeed_m_s):
    """Coordinated-turn radius V^2/(g*tan|bank|) in metres."""
    return np.asarray(airspeed_m_s, dtype=float) ** 2 / (GRAVITY_M_S2 * np.tan(np.abs(bank_rad)))


def velocity_en_from_heading(psi_rad, speed_m_s):
    """East and north velocity components of motion along heading psi (CW from north)."""
    return speed_m_s * np.sin(psi_rad), speed_m_s * np.cos(psi_rad)


def course_cw_from_north(vel_east_m_s, vel_north_m_s):
    """Course over ground (CW from north) in [0, 2*pi) from East/North velocity."""
    return wrap_2pi(np.arctan2(vel_east_m_s, vel_north_m_s))
