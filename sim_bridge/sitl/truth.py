"""Ground-truth state of a simulated aircraft and its versioned binary encoding.

Published by the SITL under ``swarm_agent.messages.truth_key`` (``swarm/<swarm_id>/truth/<sysid>``) for the run
recorder, separately from MAVLink. Positions are East/North metres in the swarm frame (about
the swarm origin if one is configured, else about the SITL's home).

Wire format, version 1, little-endian, 80 bytes::

    u8 version, u8 sysid, u8 mode (Plane custom_mode), u8 flags (bit 0 = armed)
    f64 sim_time_s, f64 lat_deg, f64 lon_deg, f64 east_m, f64 north_m
    f32 alt_m (AMSL), f32 heading_cw_from_north_rad (psi), f32 phi_ccw_from_east_rad,
    f32 bank_rad, f32 airspeed_m_s, f32 groundspeed_m_s, f32 vel_east_m_s, f32 vel_north_m_s,
    f32 yaw_rate_rad_s
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

TRUTH_VERSION = 1
TRUTH_RATE_HZ = 20.0  # samples per simulated second, unless asked otherwise
_FORMAT = struct.Struct("<BBBBdddddfffffffff")
TRUTH_SIZE = _FORMAT.size
_FLAG_ARMED = 0x01
# The same layout as a NumPy record, for reading a log of encodings at once (``truth_records``)
TRUTH_DTYPE = np.dtype([
    ("version", "u1"), ("sysid", "u1"), ("mode", "u1"), ("flags", "u1"), ("sim_time_s", "<f8"), ("lat_deg", "<f8"),
    ("lon_deg", "<f8"), ("east_m", "<f8"), ("north_m", "<f8"), ("alt_m", "<f4"), ("heading_cw_from_north_rad", "<f4"),
    ("phi_ccw_from_east_rad", "<f4"), ("bank_rad", "<f4"), ("airspeed_m_s", "<f4"), ("groundspeed_m_s", "<f4"),
    ("vel_east_m_s", "<f4"), ("vel_north_m_s", "<f4"), ("yaw_rate_rad_s", "<f4"),
])
assert TRUTH_DTYPE.itemsize == TRUTH_SIZE


def truth_header_error(data: bytes) -> str | None:
    """Why ``TruthState.decode`` would refuse ``data`` (its version and size), or None: the check a
    recorder makes of every sample without decoding it."""
    if len(data) < 1:
        return "empty truth message"
    if data[0] != TRUTH_VERSION:
        return f"unsupported truth version {data[0]}"
    if len(data) != TRUTH_SIZE:
        return f"truth message of {len(data)} bytes, expected {TRUTH_SIZE}"
    return None


def truth_records(encodings: bytes) -> np.ndarray:
    """Encodings that passed ``truth_header_error``, back to back, as a ``TRUTH_DTYPE`` array."""
    return np.frombuffer(encodings, dtype=TRUTH_DTYPE)


@dataclass(frozen=True)
class TruthState:
    """True state of one aircraft at one simulated instant."""

    sysid: int
    mode: int
    armed: bool
    sim_time_s: float
    lat_deg: float
    lon_deg: float
    east_m: float
    north_m: float
    alt_m: float
    heading_cw_from_north_rad: float
    phi_ccw_from_east_rad: float
    bank_rad: float
    airspeed_m_s: float
    groundspeed_m_s: float
    vel_east_m_s: float
    vel_north_m_s: float
    yaw_rate_rad_s: float

    def encode(self) -> bytes:
        """Binary encoding (version ``TRUTH_VERSION``)."""
        return _FORMAT.pack(
            TRUTH_VERSION, self.sysid, self.mode, _FLAG_ARMED if self.armed else 0,
            self.sim_time_s, self.lat_deg, self.lon_deg, self.east_m, self.north_m, self.alt_m,
            self.heading_cw_from_north_rad, self.phi_ccw_from_east_rad, self.bank_rad, self.airspeed_m_s,
            self.groundspeed_m_s, self.vel_east_m_s, self.vel_north_m_s, self.yaw_rate_rad_s,
        )

    @classmethod
    def decode(cls, data: bytes) -> "TruthState":
        """Decode bytes made by ``encode``; raises ValueError on a wrong version or size."""
        error = truth_header_error(data)
        if error is not None:
            raise ValueError(error)
        _version, sysid, mode, flags, *rest = _FORMAT.unpack(data)
        return cls(sysid, mode, bool(flags & _FLAG_ARMED), *rest)

