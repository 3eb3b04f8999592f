"""The messages passed between the parts, defined once: telemetry, peer state, setpoint.

Positions are East-North metres in the swarm frame (about the configured origin); headings
``phi`` are counter-clockwise from east; turn rates counter-clockwise positive. Times are
seconds on the swarm time base: the autopilot's clock (UTC in flight, the shared simulated
clock in SITL runs).

``PeerState`` has a versioned little-endian wire encoding (60 bytes, 124 signed);
``decode_peer_state`` rejects anything malformed with ``PeerStateError`` naming the reason, so
that receivers can count and drop it. The Zenoh keys the swarm's messages travel under are defined at the end.
"""

from __future__ import annotations

import enum
import math
import re
import struct
from dataclasses import dataclass


class PeerStatus(enum.IntFlag):
    """Flags a vehicle sets on the state it shares."""

    NOMINAL = 0
    TELEMETRY_STALE = 1  # own telemetry old: the last known position, repeated; agent not commanding
    AUTOPILOT_LINK_LOST = 2  # no heartbeat from the autopilot: the last known state, repeated
    NOT_COMMANDING = 4  # waiting, or handed off to an operator until handed back; agent only publishes
    AVOIDING = 8  # eq. 23 rotation (or eq. 9 fade, or an intruder's sidestep) active
    INTRUDER_ALERT = 16  # an intruder the rule does not guarantee separation from (core.intruders.IntruderAlert)
    CLOCK_FAULT = 32  # every peer heard is beyond our signed-state window: holding, agent not commanding

    @classmethod
    def known(cls) -> int:
        return int(cls.TELEMETRY_STALE | cls.AUTOPILOT_LINK_LOST | cls.NOT_COMMANDING | cls.AVOIDING
                   | cls.INTRUDER_ALERT | cls.CLOCK_FAULT)


@dataclass(frozen=True)
class Telemetry:
    """What the agent knows of its own aircraft from one position sample."""

    swarm_time_s: float  # autopilot time of the sample, on the swarm time base
    position_m: tuple[float, float]  # East, North about the swarm origin
    course_ccw_from_east_rad: float  # phi: course over ground (heading when nearly still), CCW from east
    turn_rate_rad_s: float  # omega = -psi-dot (the Euler yaw rate), counter-clockwise positive
    ground_speed_m_s: float
    mode_name: str  # the autopilot's mode, e.g. "GUIDED"
    guided: bool  # in the mode in which the autopilot takes the agent's setpoints
    wind_en_m_s: tuple[float, float] = (0.0, 0.0)  # where the air moves to, East-North: the autopilot's estimate

    @property
    def ground_velocity_en_m_s(self) -> tuple[float, float]:
        return (self.ground_speed_m_s * math.cos(self.course_ccw_from_east_rad),
                self.ground_speed_m_s * math.sin(self.course_ccw_from_east_rad))


@dataclass(frozen=True)
class Setpoint:
    """What the agent asks of the autopilot this tick: everything the link sends."""

    agent_time_ms: int  # when it is sent: the agent's wall milliseconds since it started
    turn_rate_rad_s: float  # omega, counter-clockwise positive (saturated to omega-bar)
    bank_rad: float  # coordinated-turn bank for omega at the airspeed; positive = right wing down
    airspeed_m_s: float
    altitude_m: float  # above the swarm origin


@dataclass(frozen=True)
class PeerState:
    """What each vehicle shares with its neighbours (Remark 3.1: its auxiliary position)."""

    vehicle_id: int
    seq: int  # increases by one per publication
    time_s: float  # swarm time base
    position_m: tuple[float, float]  # the vehicle, for the range model and for failsafes
    aux_position_m: tuple[float, float]  # z^alpha
    heading_rad: float  # phi
    speed_m_s: float
    status: PeerStatus = PeerStatus.NOMINAL
    # a silent peer's ghost: where its aircraft loiters should its agent fall silent (its
    # autopilot's GUIDED target point) and how far from it it may then be (ghost_stray_m); the
    # vehicle position and 0 while the agent holds no such point (not commanding)
    loiter_point_m: tuple[float, float] | None = None  # None: position_m
    ghost_radius_m: float = 0.0

    @property
    def ghost_point_m(self) -> tuple[float, float]:
        return self.position_m if self.loiter_point_m is None else self.loiter_point_m


@dataclass(frozen=True)
class TrafficReport:
    """One report of traffic outside the swarm, from the autopilot's ADS-B list (ADSB_VEHICLE,
    docs/mavlink.md "Traffic"): an aircraft that neither runs the controller nor shares an auxiliary."""

    icao_address: int  # 24-bit ICAO address
    time_s: float  # swarm time of the position: when it was received, less the report's time since last contact
    position_m: tuple[float, float]  # East, North about the swarm origin
    altitude_m: float | None  # above mean sea level, as ArduPilot reads every report; None: not valid
    velocity_en_m_s: tuple[float, float] | None  # East, North over the ground; None: heading or speed not valid
    climb_m_s: float | None  # up positive; None: not valid
    emitter_type: int  # ADSB_EMITTER_TYPE: 0 no information, 1 light, ..., 14 UAV, 19 point obstacle


class PeerStateError(ValueError):
    """A peer payload that must be dropped; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


PEER_STATE_MAGIC = b"SWPS"
PEER_STATE_VERSION = 2  # 2: the loiter point and ghost radius
_FORMAT = struct.Struct("<4sBBHIId9f")  # magic, version, status, reserved, id, seq, time, 9 floats
PEER_STATE_SIZE = _FORMAT.size  # 60 bytes
MAX_ABS_COORDINATE_M = 1.0e6  # float32 keeps centimetres out to here

# Signed form (docs/security.md): the 60 bytes above, then an Ed25519 signature by the vehicle's
# key over peer_state_signing_context(swarm) + those 60 bytes. The context binds a state to its
# swarm, so that a state of one swarm does not verify in another that shares keys.
PEER_SIGNATURE_SIZE = 64
SIGNED_PEER_STATE_SIZE = PEER_STATE_SIZE + PEER_SIGNATURE_SIZE  # 124 bytes


def peer_state_signing_context(swarm_id: str) -> bytes:
    return b"SWPS-ed25519\0" + swarm_id.encode("ascii") + b"\0"


def encode_peer_state(state: PeerState) -> bytes:
    x, y = state.position_m
    ax, ay = state.aux_position_m
    lx, ly = state.ghost_point_m
    return _FORMAT.pack(
        PEER_STATE_MAGIC, PEER_STATE_VERSION, int(state.status), 0,
        state.vehicle_id, state.seq & 0xFFFFFFFF, state.time_s,
        x, y, ax, ay, state.heading_rad, state.speed_m_s, lx, ly, state.ghost_radius_m,
    )


_KNOWN_STATUS_BITS = PeerStatus.known()
_STATUS_BY_BITS = tuple(PeerStatus(bits) for bits in range(_KNOWN_STATUS_BITS + 1))  # IntFlag() is slow
_FOUR_PI = 4.0 * math.pi


def decode_peer_state(payload: bytes | bytearray | memoryview) -> PeerState:
    """Parse and validate; raise PeerStateError(reason) on anything a receiver must drop.

    Every state of every peer passes through here at the publish rate: the checks are ordered
    and written for the common, valid case (about 1 us).
    """
    if len(payload) != PEER_STATE_SIZE:
        raise PeerStateError("size", f"{len(payload)} bytes, expected {PEER_STATE_SIZE}")
    magic, version, status, _, vid, seq, t, x, y, ax, ay, phi, speed, lx, ly, lr = _FORMAT.unpack(payload)
    if magic != PEER_STATE_MAGIC:
        raise PeerStateError("magic", f"{magic!r}")
    if version != PEER_STATE_VERSION:
        raise PeerStateError("version", f"version {version}, this build speaks {PEER_STATE_VERSION}")
    if status & ~_KNOWN_STATUS_BITS:
        raise PeerStateError("status", f"unknown status bits {status:#x}")
    # NaN or inf anywhere makes the sum non-finite; only then is each value looked at
    if not math.isfinite(t + x + y + ax + ay + phi + speed + lx + ly + lr):
        values = (t, x, y, ax, ay, phi, speed, lx, ly, lr)
        if not all(math.isfinite(v) for v in values):
            raise PeerStateError("non_finite", f"NaN or inf in {values}")
    if max(abs(x), abs(y), abs(ax), abs(ay), abs(lx), abs(ly)) > MAX_ABS_COORDINATE_M:
        raise PeerStateError("range", f"position beyond {MAX_ABS_COORDINATE_M:g} m")
    if not (-_FOUR_PI <= phi <= _FOUR_PI and 0.0 <= speed < 1000.0 and 0.0 <= lr <= MAX_ABS_COORDINATE_M):
        raise PeerStateError("range", f"heading {phi} rad, speed {speed} m/s or ghost radius {lr} m out of range")
    if vid == 0:
        raise PeerStateError("vehicle_id", "vehicle id 0")
    loiter = None if lr == 0.0 and (lx, ly) == (x, y) else (lx, ly)  # none held: the vehicle position, 0
    return PeerState(vid, seq, t, (x, y), (ax, ay), phi, speed, _STATUS_BY_BITS[status], loiter, lr)


# --- The swarm's Zenoh key space (docs/zenoh.md) ------------------------------------------
#
#   swarm/<swarm>/state/<id>            PeerState (above), one key per vehicle
#   swarm/<swarm>/state/<i>_<j>/<id>    the same with area cells on: (i, j) = area_cell(position)
#   swarm/<swarm>/alive/<id>            liveliness token, held while the agent runs
#   swarm/<swarm>/truth/<sysid>         ground truth, published by simulators only
#                                       (sim_bridge/sitl/truth.py has its encoding)
#
# <swarm> is one key chunk (``valid_swarm_id``), <id> a vehicle id in canonical decimal.

MAX_VEHICLE_ID = 0xFFFFFFFF  # uint32 on the wire
MAX_ICAO_ADDRESS = 0xFFFFFF  # ICAO aircraft addresses are 24 bits (ArduPilot drops larger ones)
_SWARM_ID_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_VEHICLE_ID_RE = re.compile(r"^[1-9][0-9]{0,9}$")


def valid_swarm_id(swarm_id: object) -> bool:
    """One key chunk: letters, digits, '_', '.', '-' (no separator, no wildcard)."""
    return isinstance(swarm_id, str) and bool(_SWARM_ID_RE.match(swarm_id))


def state_prefix(swarm_id: str) -> str:
    """Every state key of the swarm starts with this."""
    return f"swarm/{swarm_id}/state/"


def state_key(swarm_id: str, vehicle_id: int) -> str:
    return f"{state_prefix(swarm_id)}{vehicle_id}"


def area_cell(position_m: tuple[float, float], cell_m: float) -> tuple[int, int]:
    """The area cell (i, j) of an East-North position: ``floor(east / cell_m), floor(north / cell_m)``."""
    return math.floor(position_m[0] / cell_m), math.floor(position_m[1] / cell_m)


def area_state_key(swarm_id: str, cell: tuple[int, int], vehicle_id: int) -> str:
    return f"{state_prefix(swarm_id)}{cell[0]}_{cell[1]}/{vehicle_id}"


def states_key_expr(swarm_id: str, cell: tuple[int, int] | None = None) -> str:
    """Subscription to the states of one cell, or (``None``) to the one-key-per-vehicle form."""
    return f"{state_prefix(swarm_id)}*" if cell is None else f"{state_prefix(swarm_id)}{cell[0]}_{cell[1]}/*"


def all_states_key_expr(swarm_id: str) -> str:
    """Subscription to every state of the swarm, with or without area cells."""
    return f"{state_prefix(swarm_id)}**"


def alive_prefix(swarm_id: str) -> str:
    return f"swarm/{swarm_id}/alive/"


def alive_key(swarm_id: str, vehicle_id: int) -> str:
    return f"{alive_prefix(swarm_id)}{vehicle_id}"


def truth_key(swarm_id: str, sysid: int) -> str:
    return f"swarm/{swarm_id}/truth/{sysid}"


def all_truth_key_expr(swarm_id: str) -> str:
    return f"swarm/{swarm_id}/truth/*"


def vehicle_id_of_key(key: str) -> int | None:
    """The vehicle id a state, liveliness or truth key ends in; None if its last chunk is not one."""
    chunk = key.rpartition("/")[2]
    if not _VEHICLE_ID_RE.match(chunk):
        return None
    vid = int(chunk)
    return vid if vid <= MAX_VEHICLE_ID else None
