"""Commands the loop wants accepted, sent without waiting for their answers.

After start-up the loop never waits for an answer: it goes on flying, publishing and checking
its failsafes. Each wanted set (by name: ``stream``, ``speed_altitude``) is sent once; all
accepted ends it; a refusal, or answers still missing after the autopilot's command timeout,
is counted as ``<name>_requests_failed`` and the set is sent again. Never fatal.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from swarm_agent.autopilots.base import Autopilot, AutopilotError, CommandRequest

log = logging.getLogger(__name__)


@dataclass
class _Wanted:
    requests: tuple[CommandRequest, ...]
    sent_wall_s: float | None = None


class Requests:
    def __init__(self, autopilot: Autopilot, counters: Counter[str], wall_clock: Callable[[], float], vehicle_id: int):
        self.autopilot = autopilot
        self.counters = counters
        self.wall = wall_clock
        self.vehicle_id = vehicle_id
        self._wanted: dict[str, _Wanted] = {}

    def __contains__(self, name: str) -> bool:
        return name in self._wanted

    def want(self, name: str, requests: tuple[CommandRequest, ...]) -> None:
        """Send these (again) at the next ``follow_up``, in place of any earlier set of the name."""
        self._wanted[name] = _Wanted(requests)

    def drop(self, name: str) -> None:
        """No longer wanted: its answers are not collected any more."""
        wanted = self._wanted.pop(name, None)
        if wanted is not None:
            self.autopilot.forget(wanted.requests)

    def follow_up(self) -> None:
        for name in list(self._wanted):
            self._follow_up(name)

    def _follow_up(self, name: str) -> None:
        wanted = self._wanted[name]
        now = self.wall()
        if wanted.sent_wall_s is not None:
            done, refused = self.autopilot.outcome(wanted.requests)
            if done:
                self.drop(name)
                return
            if not refused and now - wanted.sent_wall_s < self.autopilot.command_timeout_s:
                return
            self.counters[f"{name}_requests_failed"] += 1
            why = f"autopilot answered {', '.join(refused)}" if refused else "not all answered"
            log.warning("vehicle %d: %s requests failed (%s); asking again", self.vehicle_id, name, why)
        try:
            self.autopilot.send_requests(wanted.requests)
        except AutopilotError as exc:  # the connection dropped meanwhile: the loop reconnects
            self.counters[f"{name}_requests_failed"] += 1
            log.warning("vehicle %d: %s", self.vehicle_id, exc)
            return
        wanted.sent_wall_s = now
