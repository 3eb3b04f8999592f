"""Is the autopilot's position stream as fast as the agent asked? Judged on the autopilot's clock.

Stream rates belong to a link, and whoever shares it (a ground station, a router such as
MAVProxy) can set them lower after the agent has asked. A slow stream means a slow control
loop, so the agent asks again.
"""

from __future__ import annotations


class StreamRateWatch:
    """Samples counted over windows of ``window_s`` autopilot seconds; a window whose rate is
    under ``slow_share`` of ``rate_hz`` is slow. A gap longer than a window (no telemetry at
    all) starts a new window: that is stale telemetry, not a slow stream."""

    def __init__(self, rate_hz: float, window_s: float = 2.0, slow_share: float = 0.5):
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.slow_share = slow_share
        self._start_s: float | None = None
        self._last_s: float | None = None
        self._count = 0

    def observe(self, count: int, time_s: float) -> bool | None:
        """``count`` samples, the newest stamped ``time_s``. True or False when a window closes
        (slow or not), None meanwhile."""
        if self._start_s is None or self._last_s is None or not 0.0 <= time_s - self._last_s <= self.window_s:
            self._start_s, self._last_s, self._count = time_s, time_s, 0
            return None
        self._last_s = time_s
        self._count += count
        span = time_s - self._start_s
        if span < self.window_s:
            return None
        slow = self._count < self.slow_share * self.rate_hz * span
        self._start_s, self._count = time_s, 0
        return slow
