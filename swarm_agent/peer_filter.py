"""What stands between the peer subscription and the neighbour table.

In flight that is nothing: ``DirectDelivery`` hands every state on as it arrives (the real
radio already decided range, loss and delay). Simulations plug in ``sim_bridge.radio.LiveRadio``,
which applies the simulated radio to the same stream.
"""

from __future__ import annotations

from typing import Protocol

from swarm_agent.messages import PeerState, Telemetry


class PeerFilter(Protocol):
    def offer(self, state: PeerState, own: Telemetry | None, now_s: float) -> None:
        """A state has arrived at ``now_s`` (swarm time)."""

    def release(self, now_s: float) -> list[PeerState]:
        """The states that reach the neighbour table by ``now_s``, oldest first."""

    def stats(self) -> dict[str, int]:
        """Counters for the agent's statistics: ``delivered`` and what was held back, by reason."""


class DirectDelivery:
    def __init__(self) -> None:
        self._pending: list[PeerState] = []
        self._delivered = 0

    def offer(self, state: PeerState, own: Telemetry | None, now_s: float) -> None:
        self._pending.append(state)

    def release(self, now_s: float) -> list[PeerState]:
        out, self._pending = self._pending, []
        self._delivered += len(out)
        return out

    def stats(self) -> dict[str, int]:
        return {"delivered": self._delivered}
