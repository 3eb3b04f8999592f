"""Per-tick timing of the control loop: compute time, telemetry-to-setpoint latency, deadlines."""

from __future__ import annotations

import numpy as np


class TickTimer:
    """Keeps the last ``window`` ticks and the autopilot-clock rate (speedup) seen so far."""

    def __init__(self, period_s: float, window: int = 4096):
        self.period_s = period_s  # control period on the autopilot's clock
        self._compute = np.zeros(window)
        self._latency = np.zeros(window)
        self._n = 0
        self.deadline_misses = 0
        self.speedup = 1.0  # autopilot seconds per wall second, smoothed
        self._last_wall: float | None = None

    def observe_clock(self, autopilot_dt_s: float, wall_now_s: float) -> None:
        if self._last_wall is not None and autopilot_dt_s > 0:
            wall_dt = wall_now_s - self._last_wall
            if wall_dt > 0:
                self.speedup += 0.05 * (min(autopilot_dt_s / wall_dt, 1e3) - self.speedup)
        self._last_wall = wall_now_s

    def record(self, compute_s: float, latency_s: float) -> None:
        k = self._n % self._compute.size
        self._compute[k] = compute_s
        self._latency[k] = latency_s
        self._n += 1
        if latency_s > self.period_s / max(self.speedup, 1e-3):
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
