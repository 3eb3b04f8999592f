"""Kinematic fixed-wing flight model (pure, no I/O).

Constant-airspeed coordinated-turn kinematics in the local East-North frame:

* bank follows the commanded bank after a dead time (``roll_delay_s``) through a first-order
  lag (time constant ``roll_tc_s``, 0 = ideal) and never exceeds ``roll_limit_rad``;
* yaw rate ``psi_dot = eta*g*tan(bank)/V`` (positive bank = right wing down = heading increasing
  clockwise; ``turn_efficiency`` eta = 1 is the coordinated turn);

The defaults are fitted to ArduPilot's own SITL ``plane`` model flown by ArduPlane 4.6.3
(benchmarks/calibrate_flight_model.py; the fit and its residuals are in docs/flying.md).
* ground velocity = airspeed along the heading + constant wind + turbulence (``Turbulence``);
* airspeed and altitude move towards their targets at bounded rates and are then held.

Guidance (what produces the commanded bank) is one of ``WingsLevel``, ``BankHold``,
``HeadingHold`` and ``Orbit``; the vehicle layer chooses it from the flight mode.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

from swarm_agent.core.frames import (
    GRAVITY_M_S2,
    bank_for_yaw_rate,
    course_cw_from_north,
    turn_radius_for_bank,
    velocity_en_from_heading,
    wrap_2pi,
    wrap_pi,
    yaw_rate_for_bank,
)

PHYSICS_RATE_HZ = 100
PHYSICS_DT_S = 1.0 / PHYSICS_RATE_HZ
# ArduPilot's SITL filters its gust speed by 0.98 per 1/1200 s physics step: -1/(1200 ln 0.98)
TURBULENCE_TC_S = 0.0413


class Turbulence:
    """SIM_WIND_TURB as ArduPilot's SITL models it: a horizontal gust whose speed is a
    first-order Gauss-Markov process of standard deviation ``std_m_s`` and time constant
    ``TURBULENCE_TC_S``, blowing in a direction drawn anew at every step."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.speed_m_s = 0.0

    def gust_en_m_s(self, std_m_s: float, dt_s: float) -> tuple[float, float]:
        if std_m_s <= 0.0:
            self.speed_m_s = 0.0
            return 0.0, 0.0
        keep = math.exp(-dt_s / TURBULENCE_TC_S)
        self.speed_m_s = keep * self.speed_m_s + std_m_s * math.sqrt(1.0 - keep * keep) * self.rng.gauss(0.0, 1.0)
        azimuth = self.rng.uniform(0.0, 2.0 * math.pi)
        return self.speed_m_s * math.cos(azimuth), self.speed_m_s * math.sin(azimuth)


@dataclass(frozen=True)
class WingsLevel:
    """Fly straight: commanded bank 0."""


@dataclass(frozen=True)
class BankHold:
    """Hold a commanded bank angle (radians, positive right wing down)."""

    bank_rad: float


@dataclass(frozen=True)
class HeadingHold:
    """Turn to a heading (CW from north) as ArduPlane's GUIDED_CHANGE_HEADING does.

    The bank is limited by ``atan(lat_accel_limit/g)`` as well as by the roll limit.
    ``use_course`` steers the ground track instead of the heading.
    """

    heading_rad: float
    lat_accel_limit_m_s2: float
    use_course: bool = False


@dataclass(frozen=True)
class Orbit:
    """Circle a centre (East/North metres) at a radius; clockwise when ``clockwise``."""

    center_east_m: float
    center_north_m: float
    radius_m: float
    clockwise: bool = True


Guidance = WingsLevel | BankHold | HeadingHold | Orbit


@dataclass(frozen=True)
class ModelParams:
    """Aircraft model parameters."""

    roll_limit_rad: float = math.radians(45.0)
    roll_tc_s: float = 0.29
    roll_delay_s: float = 0.3
    turn_efficiency: float = 0.72
    wind_east_m_s: float = 0.0
    wind_north_m_s: float = 0.0
    max_accel_m_s2: float = 1.5
    max_climb_m_s: float = 4.3
    heading_gain_per_s: float = 1.0
    orbit_gain: float = 2.0


@dataclass
class AircraftState:
    """True state of the aircraft in the local East-North frame."""

    t_s: float = 0.0
    east_m: float = 0.0
    north_m: float = 0.0
    alt_m: float = 100.0
    heading_rad: float = 0.0
    bank_rad: float = 0.0
    airspeed_m_s: float = 20.0
    climb_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    roll_rate_rad_s: float = 0.0
    bank_cmd_queue: tuple[float, ...] = ()  # commanded banks of the last roll_delay_s, oldest first
    target_airspeed_m_s: float = 20.0
    target_alt_m: float = 100.0
    climb_limit_m_s: float = 0.0  # 0 = use ModelParams.max_climb_m_s
    guidance: Guidance = field(default_factory=WingsLevel)
    gust_en_m_s: tuple[float, float] = (0.0, 0.0)  # turbulence of the last step, East-North

    def ground_velocity_en(self, params: ModelParams) -> tuple[float, float]:
        """Ground velocity (east, north) in m/s."""
        ve, vn = velocity_en_from_heading(self.heading_rad, self.airspeed_m_s)
        return ve + params.wind_east_m_s + self.gust_en_m_s[0], vn + params.wind_north_m_s + self.gust_en_m_s[1]

    def groundspeed_m_s(self, params: ModelParams) -> float:
        ve, vn = self.ground_velocity_en(params)
        return math.hypot(ve, vn)

    def course_rad(self, params: ModelParams) -> float:
        """Course over ground, CW from north in [0, 2*pi)."""
        ve, vn = self.ground_velocity_en(params)
        if math.hypot(ve, vn) < 1e-6:
            return self.heading_rad
        return course_cw_from_north(ve, vn)


ORBIT_TURN_FACTOR = 1.1  # an orbit is never flown tighter than this many of the tightest turns


def orbit_radius_m(loiter_radius_m: float, airspeed_m_s: float, roll_limit_rad: float,
                   turn_efficiency: float = ModelParams.turn_efficiency) -> float:
    """The radius an orbit is flown at: |WP_LOITER_RAD|, but never under 1.1 times the tightest
    turn the roll limit allows at the airspeed."""
    return max(abs(loiter_radius_m),
               ORBIT_TURN_FACTOR * turn_radius_for_bank(roll_limit_rad, airspeed_m_s, turn_efficiency))


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _bank_to_track(err_rad: float, ff_yaw_rate: float, state: AircraftState, params: ModelParams,
                   bank_limit: float) -> float:
    gain = params.heading_gain_per_s
    if params.roll_tc_s > 0.0:
        gain = min(gain, 0.25 / params.roll_tc_s)  # keeps the lagged loop overdamped
    yaw_rate_cmd = ff_yaw_rate + gain * err_rad
    bank = float(bank_for_yaw_rate(yaw_rate_cmd, state.airspeed_m_s, params.turn_efficiency))
    return _clamp(bank, -bank_limit, bank_limit)


def commanded_bank(state: AircraftState, params: ModelParams) -> float:
    """Bank command (rad) the current guidance asks for, within the limits."""
    lim = params.roll_limit_rad
    g = state.guidance
    if isinstance(g, BankHold):
        return _clamp(g.bank_rad, -lim, lim)
    if isinstance(g, HeadingHold):
        lim = min(lim, math.atan(max(g.lat_accel_limit_m_s2, 0.0) / GRAVITY_M_S2))
        current = state.course_rad(params) if g.use_course else state.heading_rad
        return _bank_to_track(float(wrap_pi(g.heading_rad - current)), 0.0, state, params, lim)
    if isinstance(g, Orbit):
        return _orbit_bank(g, state, params)
    return 0.0


def _orbit_bank(g: Orbit, state: AircraftState, params: ModelParams) -> float:
    de = state.east_m - g.center_east_m
    dn = state.north_m - g.center_north_m
    dist = math.hypot(de, dn)
    radius = max(g.radius_m, 1.0)
    sign = 1.0 if g.clockwise else -1.0
    bearing_from_centre = math.atan2(de, dn)  # CW from north
    # vector field: tangent on the circle, towards the centre far outside, outwards inside
    offset = math.atan(params.orbit_gain * (dist - radius) / radius)
    desired_course = bearing_from_centre + sign * (math.pi / 2.0 + offset)
    gs = state.groundspeed_m_s(params)
    ff = sign * gs / radius if dist > 0.5 * radius else 0.0
    err = float(wrap_pi(desired_course - state.course_rad(params)))
    return _bank_to_track(err, ff, state, params, params.roll_limit_rad)


def step(state: AircraftState, params: ModelParams, dt_s: float = PHYSICS_DT_S,
         gust_en_m_s: tuple[float, float] = (0.0, 0.0)) -> AircraftState:
    """Advance the aircraft by one fixed physics step; returns a new state."""
    bank_cmd = commanded_bank(state, params)
    queue = state.bank_cmd_queue
    delay_steps = round(params.roll_delay_s / dt_s)
    if delay_steps > 0:
        queue = queue + (bank_cmd,)
        if len(queue) <= delay_steps:  # at the start: what was commanded before is the bank it had
            queue = (state.bank_rad,) * (delay_steps + 1 - len(queue)) + queue
        queue = queue[-delay_steps - 1:]
        bank_cmd = queue[0]
    if params.roll_tc_s > 0.0:
        alpha = 1.0 - math.exp(-dt_s / params.roll_tc_s)
        bank = state.bank_rad + (bank_cmd - state.bank_rad) * alpha
    else:
        bank = bank_cmd
    bank = _clamp(bank, -params.roll_limit_rad, params.roll_limit_rad)

    dv = _clamp(state.target_airspeed_m_s - state.airspeed_m_s, -params.max_accel_m_s2 * dt_s,
                params.max_accel_m_s2 * dt_s)
    airspeed = max(state.airspeed_m_s + dv, 1.0)
    yaw_rate = yaw_rate_for_bank(bank, airspeed, params.turn_efficiency)
    heading = float(wrap_2pi(state.heading_rad + yaw_rate * dt_s))

    # a climb rate asked for (GUIDED_CHANGE_ALTITUDE's param3) within what the aircraft can climb
    climb_lim = params.max_climb_m_s if state.climb_limit_m_s <= 0.0 else min(state.climb_limit_m_s,
                                                                               params.max_climb_m_s)
    dz = _clamp(state.target_alt_m - state.alt_m, -climb_lim * dt_s, climb_lim * dt_s)

    mid_heading = state.heading_rad + 0.5 * yaw_rate * dt_s
    ve, vn = velocity_en_from_heading(mid_heading, airspeed)
    ve, vn = ve + params.wind_east_m_s + gust_en_m_s[0], vn + params.wind_north_m_s + gust_en_m_s[1]
    return replace(
        state,
        t_s=state.t_s + dt_s,
        east_m=state.east_m + ve * dt_s,
        north_m=state.north_m + vn * dt_s,
        alt_m=state.alt_m + dz,
        heading_rad=heading,
        bank_rad=bank,
        airspeed_m_s=airspeed,
        climb_m_s=dz / dt_s,
        yaw_rate_rad_s=yaw_rate,
        roll_rate_rad_s=(bank - state.bank_rad) / dt_s,
        bank_cmd_queue=queue,
        gust_en_m_s=gust_en_m_s,
    )
