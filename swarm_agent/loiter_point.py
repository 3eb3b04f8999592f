"""The end state the agent keeps ready: its autopilot's GUIDED target point under the aircraft.

ArduPlane lets a roll setpoint lapse 3 s after the last one; the aircraft then stays in GUIDED
and flies to its GUIDED target point and loiters there (docs/mavlink.md, "When the agent
stops"). So while it commands, the agent moves that point to where the aircraft is, once every
``reposition_period_s`` (DO_REPOSITION, which leaves the roll stream alone), and shares it: a
silent peer's ghost is that point.

The same bookkeeping tells who owns the point. The autopilot reports it with every position
(POSITION_TARGET_GLOBAL_INT). Once one of the points the agent sent has been reported, a report
that is none of them says that someone else moved it: a ground station's go-to, or GUIDED
entered again by a fence recovery or a pilot (docs/mavlink.md, "Operator handoff").

Pure bookkeeping on the swarm time base; the agent sends and reads through its ``Autopilot``.
"""

from __future__ import annotations

import math
from collections import deque

from swarm_agent.autopilots.base import GuidedTarget

MATCH_M = 0.5  # a reported point within this of one sent is that one (1e-7 degree is ~1 cm)
KEPT_SENT = 4  # points sent recently that a report may still show
TIME_TOLERANCE_S = 1e-3  # swarm times are UTC seconds: float64 resolves ~0.2 us of them


class LoiterPoint:
    def __init__(self, period_s: float, fresh_s: float):
        self.period_s = period_s
        self.fresh_s = fresh_s  # a report this old or younger may be acted on
        self.point_m: tuple[float, float] | None = None  # ours, as the autopilot reported it
        self._sent: deque[tuple[float, float]] = deque(maxlen=KEPT_SENT)
        self._last_sent_s = -math.inf
        self._seen_report_s = -math.inf

    def restart(self) -> None:
        """A new engagement: nothing of ours in the autopilot yet (its point is where GUIDED began)."""
        self.point_m = None
        self._sent.clear()
        self._last_sent_s = -math.inf

    def observe(self, target: GuidedTarget | None) -> bool:
        """Take the autopilot's latest report; False if it shows a point someone else set."""
        if target is None or target.swarm_time_s <= self._seen_report_s:
            return True
        self._seen_report_s = target.swarm_time_s
        for point in self._sent:
            if math.dist(point, target.position_m) <= MATCH_M:
                self.point_m = point
                return True
        return self.point_m is None  # before ours is first seen it is GUIDED's own

    def due(self, now_s: float, target: GuidedTarget | None) -> bool:
        """Time to move the point, right after a fresh report that showed ours (or GUIDED's own,
        before ours): the shorter the time from that report to the move, the smaller the chance
        that a ground station's go-to lands unseen in between and is overwritten."""
        return (now_s - self._last_sent_s >= self.period_s - TIME_TOLERANCE_S and target is not None
                and now_s - target.swarm_time_s <= self.fresh_s)

    def sent(self, point_m: tuple[float, float], now_s: float) -> None:
        self._sent.append(point_m)
        self._last_sent_s = now_s
