"""Our SITL's flight model against the real firmware: the same step inputs flown by each, the
responses recorded on the autopilot's own time, and the model's parameters fitted to them.

The flight (:func:`fly_steps`, in GUIDED, on any MAVLink connection to either autopilot):

1. roll setpoints (SET_ATTITUDE_TARGET, mask 198) at 20 Hz: 0, +30, -30, +50, 0 degrees;
2. wings level held the same way while the airspeed is stepped with GUIDED_CHANGE_SPEED
   (cruise - 6, then cruise + 4 m/s, then back);
3. and while the altitude is stepped up 30 m with GUIDED_CHANGE_ALTITUDE, then back.

What is fitted (:func:`fit`), each to the firmware's response and to ours:

* the bank's response to its setpoint as a first-order lag with a dead time (``roll_tc_s``);
* the turn rate at bank against the coordinated turn, g·tan(bank)/V (the ratio: the turn
  efficiency, 1 for a coordinated turn);
* the largest airspeed change per second (``max_accel_m_s2``) and climb rate (``max_climb_m_s``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_agent.autopilots import arduplane
from swarm_agent.autopilots.base import CommandRequest
from swarm_agent.core.frames import GRAVITY_M_S2
from swarm_agent.messages import Setpoint
from swarm_agent.transport.mavlink_codec import command_message, euler_yaw_rate_rad_s

SETPOINT_RATE_HZ = 20.0
STREAMS_HZ = {mavlink.MAVLINK_MSG_ID_ATTITUDE: 25.0, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 25.0,
              mavlink.MAVLINK_MSG_ID_VFR_HUD: 10.0}
BANK_STEPS_DEG = ((0.0, 8.0), (30.0, 12.0), (-30.0, 12.0), (50.0, 12.0), (0.0, 10.0))  # (bank, seconds)
WALL_CAP_S = 600.0


class CalibrationFailed(RuntimeError):
    """The autopilot stopped answering, or refused a step's command."""


@dataclass
class Trace:
    """One flight's record on the autopilot's time (s since boot)."""

    t_s: list[float] = field(default_factory=list)
    bank_cmd_rad: list[float] = field(default_factory=list)
    bank_rad: list[float] = field(default_factory=list)
    yaw_rate_rad_s: list[float] = field(default_factory=list)  # d(heading)/dt, clockwise positive
    airspeed_t_s: list[float] = field(default_factory=list)
    airspeed_m_s: list[float] = field(default_factory=list)
    airspeed_cmd_m_s: list[float] = field(default_factory=list)
    course_t_s: list[float] = field(default_factory=list)
    course_rad: list[float] = field(default_factory=list)  # of the ground velocity, clockwise from north
    alt_t_s: list[float] = field(default_factory=list)
    alt_m: list[float] = field(default_factory=list)
    alt_cmd_m: list[float] = field(default_factory=list)
    bank_segment: tuple[float, float] = (0.0, 0.0)  # the bank steps' span on t_s

    def arrays(self, *names: str) -> list[np.ndarray]:
        return [np.asarray(getattr(self, n), dtype=float) for n in names]


def _send_command(conn, sysid: int, command: int, params, frame=None) -> None:
    conn.mav.send(command_message(CommandRequest(command, tuple(params), frame=frame), sysid))


def fly_steps(conn, sysid: int, cruise_m_s: float, altitude_amsl_m: float, speed_step_s: float = 20.0,
              climb_step_s: float = 30.0) -> Trace:
    """Fly the calibration's steps on ``conn`` (the aircraft in GUIDED in the air)."""
    for msg_id, hz in STREAMS_HZ.items():
        _send_command(conn, sysid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz))
    trace = Trace()
    clock = {"ms": 0, "next_setpoint": 0.0}
    wall_end = time.monotonic() + WALL_CAP_S
    state = {"bank_cmd": 0.0, "airspeed_cmd": cruise_m_s, "alt_cmd": altitude_amsl_m}

    def pump(until_s: float) -> None:
        """Read until the autopilot's time reaches ``until_s``, roll setpoints at 20 Hz on its time."""
        while clock["ms"] / 1e3 < until_s:
            if time.monotonic() > wall_end:
                raise CalibrationFailed(f"autopilot time stuck at {clock['ms'] / 1e3:.1f} s")
            m = conn.recv_match(blocking=True, timeout=1.0)
            if m is None:
                raise CalibrationFailed("no message from the autopilot for 1 s")
            if m.get_srcSystem() != sysid or m.get_type() == "BAD_DATA":
                continue
            kind = m.get_type()
            if kind == "ATTITUDE":
                clock["ms"] = max(clock["ms"], m.time_boot_ms)
                t = m.time_boot_ms / 1e3
                trace.t_s.append(t)
                trace.bank_cmd_rad.append(state["bank_cmd"])
                trace.bank_rad.append(m.roll)
                yaw_rate = euler_yaw_rate_rad_s(m)
                trace.yaw_rate_rad_s.append(math.nan if yaw_rate is None else yaw_rate)
                if t >= clock["next_setpoint"]:
                    conn.mav.send(arduplane.attitude_target(
                        Setpoint(m.time_boot_ms, 0.0, state["bank_cmd"], cruise_m_s, altitude_amsl_m), sysid))
                    clock["next_setpoint"] = t + 1.0 / SETPOINT_RATE_HZ
            elif kind == "VFR_HUD" and clock["ms"]:
                trace.airspeed_t_s.append(clock["ms"] / 1e3)
                trace.airspeed_m_s.append(m.airspeed)
                trace.airspeed_cmd_m_s.append(state["airspeed_cmd"])
            elif kind == "GLOBAL_POSITION_INT":
                clock["ms"] = max(clock["ms"], m.time_boot_ms)
                trace.course_t_s.append(m.time_boot_ms / 1e3)
                trace.course_rad.append(math.atan2(m.vy, m.vx))
                trace.alt_t_s.append(m.time_boot_ms / 1e3)
                trace.alt_m.append(m.alt / 1e3)
                trace.alt_cmd_m.append(state["alt_cmd"])

    def guided(command: int, params) -> None:
        _send_command(conn, sysid, command, params, frame=mavlink.MAV_FRAME_GLOBAL)

    pump(0.001)
    t0 = clock["ms"] / 1e3
    pump(t0 + 2.0)  # streams settle
    start = clock["ms"] / 1e3
    for bank_deg, seconds in BANK_STEPS_DEG:
        state["bank_cmd"] = math.radians(bank_deg)
        pump(clock["ms"] / 1e3 + seconds)
    trace.bank_segment = (start, clock["ms"] / 1e3)
    state["bank_cmd"] = 0.0
    speed, altitude = arduplane.speed_and_altitude_requests(cruise_m_s, altitude_amsl_m)
    for airspeed in (cruise_m_s - 6.0, cruise_m_s + 4.0, cruise_m_s):
        state["airspeed_cmd"] = airspeed
        guided(speed.command, (speed.params[0], airspeed, 0))
        pump(clock["ms"] / 1e3 + speed_step_s)
    for alt in (altitude_amsl_m + 30.0, altitude_amsl_m):
        state["alt_cmd"] = alt
        guided(altitude.command, (0, 0, 0, 0, 0, 0, alt))
        pump(clock["ms"] / 1e3 + climb_step_s)
    return trace


# --- fits (pure) ----------------------------------------------------------------------------

def first_order_response(t: np.ndarray, u: np.ndarray, tau_s: float, delay_s: float, y0: float) -> np.ndarray:
    """y' = (u(t - delay) - y) / tau on the samples' times (u held between samples)."""
    y = np.empty_like(t)
    y[0] = y0
    u_delayed = np.interp(t - delay_s, t, u, left=u[0])
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        a = 1.0 - math.exp(-dt / tau_s) if tau_s > 0 else 1.0
        y[k] = y[k - 1] + (u_delayed[k - 1] - y[k - 1]) * a
    return y


@dataclass(frozen=True)
class LagFit:
    tau_s: float
    delay_s: float
    rms: float  # of the residual, in the response's unit


def fit_first_order_lag(t: np.ndarray, u: np.ndarray, y: np.ndarray,
                        taus=np.arange(0.05, 2.001, 0.01), delays=np.arange(0.0, 0.401, 0.02)) -> LagFit:
    """The (tau, delay) of a first-order lag with dead time that best reproduces ``y`` from ``u``
    (least squares on a grid)."""
    best = None
    for d in delays:
        for tau in taus:
            r = float(np.sqrt(np.mean((first_order_response(t, u, tau, d, y[0]) - y) ** 2)))
            if best is None or r < best.rms:
                best = LagFit(float(tau), float(d), r)
    return best


def steady_mask(t: np.ndarray, u: np.ndarray, settle_s: float = 3.0) -> np.ndarray:
    """Samples at least ``settle_s`` after the setpoint last changed."""
    changes = t[np.flatnonzero(np.diff(u) != 0) + 1]
    since = np.array([t_k - (changes[changes <= t_k].max() if (changes <= t_k).any() else -np.inf) for t_k in t])
    return since >= settle_s


def largest_rate(t: np.ndarray, y: np.ndarray, window_s: float = 2.0) -> float:
    """The largest |dy/dt| over any ``window_s`` (a rate limit's estimate, robust to noise)."""
    best = 0.0
    j = 0
    for i in range(len(t)):
        while t[i] - t[j] > window_s:
            j += 1
        if t[i] - t[j] >= 0.5 * window_s:
            best = max(best, abs(y[i] - y[j]) / (t[i] - t[j]))
    return best


@dataclass(frozen=True)
class FlightModelFit:
    """Our model's parameters as one autopilot's flight shows them."""

    roll: LagFit
    turn_rate_ratio: float  # measured / g·tan(bank)/V, steady turns (the turn efficiency)
    turn_rate_rms_rad_s: float  # of the prediction with that ratio
    max_accel_m_s2: float
    max_climb_m_s: float

    def as_dict(self) -> dict:
        return {"roll_tc_s": self.roll.tau_s, "roll_delay_s": self.roll.delay_s, "roll_rms_deg": math.degrees(self.roll.rms),
                "turn_efficiency": self.turn_rate_ratio, "turn_rate_rms_rad_s": self.turn_rate_rms_rad_s,
                "max_accel_m_s2": float(self.max_accel_m_s2), "max_climb_m_s": float(self.max_climb_m_s)}


def fit(trace: Trace) -> FlightModelFit:
    t, u, bank, yaw_rate = trace.arrays("t_s", "bank_cmd_rad", "bank_rad", "yaw_rate_rad_s")
    a, b = trace.bank_segment
    seg = (t >= a) & (t <= b)
    roll = fit_first_order_lag(t[seg], u[seg], bank[seg])
    ts, vs, vc = trace.arrays("airspeed_t_s", "airspeed_m_s", "airspeed_cmd_m_s")
    steady = steady_mask(t[seg], u[seg]) & (np.abs(u[seg]) > 0)
    airspeed = np.interp(t[seg], ts, vs)
    predicted = GRAVITY_M_S2 * np.tan(bank[seg]) / airspeed
    measured = yaw_rate[seg]
    ratio = float(np.sum(measured[steady] * predicted[steady]) / np.sum(predicted[steady] ** 2))
    rms = float(np.sqrt(np.mean((measured[steady] - ratio * predicted[steady]) ** 2)))
    tz, z = trace.arrays("alt_t_s", "alt_m")
    speed_phase = ts > b
    climb_phase = tz > b
    return FlightModelFit(roll, ratio, rms, largest_rate(ts[speed_phase], vs[speed_phase]),
                          largest_rate(tz[climb_phase], z[climb_phase]))
