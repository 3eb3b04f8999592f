"""Per-tick timing of the control loop: compute time, telemetry-to-setpoint latency, deadlines."""

from __future__ import annotations

import numpy as np


SPEEDUP_SPAN_S = 1.0  # wall seconds over which the autopilot clock's rate is measured


class TickTimer:
    """Keeps the last ``window`` ticks and the autopilot-clock rate (speedup) seen so far."""

    def __init__(self, period_s: float, window: int = 4096):
        self.period_s = period_s  # control period on the autopilot's clock
        self._compute = np.zeros(window)
        self._latency = np.zeros(window)
        self._n = 0
        self.deadline_misses = 0
        self.speedup = 1.0  # autopilot seconds per wall second, until a first span is measured
        self._span_wall_s: float | None = None  # when the span being measured began
        self._span_autopilot_s = 0.0  # autopilot seconds observed since
        self._spans = 0

    def observe_clock(self, autopilot_dt_s: float, wall_now_s: float) -> None:
        """The autopilot's clock ran ``autopilot_dt_s`` from the last sample to the one read at
        ``wall_now_s``. Its rate is measured over spans of at least SPEEDUP_SPAN_S of wall time,
        not per sample: two samples read a fraction of a millisecond apart (a step's burst split
        between two reads) would otherwise read as a rate of hundreds, and a rate so inflated
        would hide an outage from the telemetry-gap failsafe, which scales by it."""
        if self._span_wall_s is None:
            self._span_wall_s = wall_now_s
            return
        if autopilot_dt_s > 0:  # a clock that went back (a reboot) is the agent's to judge
            self._span_autopilot_s += autopilot_dt_s
        wall_span_s = wall_now_s - self._span_wall_s
        if wall_span_s >= SPEEDUP_SPAN_S:
            rate = min(self._span_autopilot_s / wall_span_s, 1e3)
            self.speedup = rate if self._spans == 0 else self.speedup + 0.5 * (rate - self.speedup)
            self._spans += 1
            self._span_wall_s, self._span_autopilot_s = wall_now_s, 0.0

    @property
    def wall_period_s(self) -> float:
        """The control period in wall seconds, at the autopilot clock's rate measured so far: a
        tick's deadline."""
        return self.period_s / max(self.speedup, 1e-3)

    def record(self, compute_s: float, latency_s: float) -> None:
        k = self._n % self._compute.size
        self._compute[k] = compute_s
        self._latency[k] = latency_s
        self._n += 1
        if latency_s > self.wall_period_s:
            self.deadline_misses += 1

    def summary(self) -> dict:
        n = min(self._n, self._compute.size)
        if n == 0:
            return {"ticks": 0}
        c, lat = self._compute[:n] * 1e3, self._latency[:n] * 1e3
        return {
            "ticks": self._n,
            "compute_ms_p50": float(np.percentile(c, 50)), "compute_ms_p99": float(np.percentile(c, 99)),
            "latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p99": float(np.percentile(lat, 99)),
            "deadline_misses": self.deadline_misses, "speedup": self.speedup,
        }


def use_realtime_priority(priority: int) -> bool:
    """Run the calling thread (only: Zenoh's threads keep theirs) under SCHED_FIFO at
    ``priority``, as flight software on a companion computer does with its control loop, so
    that other processes on the machine do not preempt a tick. False if the system refuses
    (it needs CAP_SYS_NICE or an RLIMIT_RTPRIO): the loop then runs at normal priority.
    """
    import os

    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # pid 0: this thread
    except OSError:
        return False
    return True
