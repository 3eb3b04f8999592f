"""Whether our own swarm clock is off: the clock-fault rule (docs/zenoh.md, "Clock faults").

A signed state is admitted only within ``[security] window_s`` of the receiver's swarm time
(``security/peer_auth.py``). When our clock is off by more than that, we refuse every peer and
every peer refuses us: each side holds the other as a ghost at its last loiter point while both
fly on, commanded, which the ghost argument does not cover. The rule: our clock is at fault
when every peer heard within ``recent_s`` sent its latest genuine state (signed with its key,
newer than the last one admitted from it) outside our window. One peer off among others heard
in time is that peer's fault, not ours. With a single peer heard the rule cannot tell whose
clock is wrong, and says ours: both aircraft of such a pair hold (docs/zenoh.md says what that
does and does not guarantee).

Pure bookkeeping; ``at_s`` is one monotonic clock of the receiver (the agent's wall clock).
"""

from __future__ import annotations


class ClockWatch:
    """Each peer's latest verdict: in our window (admitted) or beyond it, and when it came."""

    def __init__(self) -> None:
        self._latest: dict[int, tuple[float, bool]] = {}  # vehicle -> (at_s, in_window)

    def observe(self, vehicle_id: int, in_window: bool, at_s: float) -> None:
        self._latest[vehicle_id] = (at_s, in_window)

    def faulted(self, at_s: float, recent_s: float) -> bool:
        """Some peer was heard within ``recent_s`` before ``at_s``, and every such peer's latest
        state was beyond the window."""
        heard = False
        for seen_s, in_window in self._latest.values():
            if at_s - seen_s <= recent_s:
                if in_window:
                    return False
                heard = True
        return heard
