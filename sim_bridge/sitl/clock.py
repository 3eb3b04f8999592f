"""Simulated clock: fixed physics steps paced against wall time with a speed-up factor.

Simulated time 0 is the *start epoch* (a Unix time). At wall time ``w`` the simulation should
have reached ``speedup * (w - epoch)``; every SITL started with the same epoch and speed-up
therefore agrees on simulated time, whenever it was started. Times the SITL reports are:

* time since boot = simulated seconds since the epoch, in milliseconds wrapped to 32 bits;
* Unix time = epoch + simulated seconds (equal to wall time when ``speedup == 1``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from sim_bridge.sitl.model import PHYSICS_DT_S


BOOT_MS_MASK = 0xFFFFFFFF  # time_boot_ms is a uint32 of milliseconds


@dataclass
class SimClock:
    """Simulated time as a count of fixed physics steps."""

    speedup: float = 1.0
    epoch_unix_s: float | None = None
    dt_s: float = PHYSICS_DT_S
    steps: int = 0

    def __post_init__(self) -> None:
        if not self.speedup > 0.0:
            raise ValueError("speedup must be > 0")
        self._wall0 = time.time()
        self._mono0 = time.monotonic()
        if self.epoch_unix_s is None:
            self.epoch_unix_s = self._wall0
        # a SITL joining a run late starts at the run's current simulated time
        self.steps = max(0, int(self.target_sim_s() / self.dt_s))

    def wall_now_s(self) -> float:
        """Wall time (Unix seconds) measured on the monotonic clock."""
        return self._wall0 + (time.monotonic() - self._mono0)

    @property
    def sim_s(self) -> float:
        """Current simulated time in seconds since the epoch."""
        return self.steps * self.dt_s

    def target_sim_s(self) -> float:
        """Simulated time the run should have reached now."""
        return self.speedup * (self.wall_now_s() - self.epoch_unix_s)

    def steps_due(self) -> int:
        """Number of physics steps needed to catch up with the wall clock."""
        return max(0, int(self.target_sim_s() / self.dt_s) - self.steps)

    def advance(self) -> float:
        """Count one physics step; returns the new simulated time."""
        self.steps += 1
        return self.sim_s

    def wall_s_until_step(self, step: int) -> float:
        """Wall seconds until step ``step`` (the one from ``step * dt_s``) is due (0 if overdue)."""
        return max(0.0, self.epoch_unix_s + (step + 1) * self.dt_s / self.speedup - self.wall_now_s())

    def unix_time_s(self, sim_s: float | None = None) -> float:
        """Simulated Unix time for a simulated time (default: now)."""
        return self.epoch_unix_s + (self.sim_s if sim_s is None else sim_s)

    def boot_ms(self, sim_s: float | None = None) -> int:
        """Simulated milliseconds since boot (the epoch) for a simulated time (default: now),
        wrapped to 32 bits as ArduPilot's ``AP_HAL::millis()`` is, and as every ``time_boot_ms``
        field carries it: after 2^32 ms (49.7 days) it starts again from 0."""
        return int(round((self.sim_s if sim_s is None else sim_s) * 1000.0)) & BOOT_MS_MASK
