"""The neighbour table: what the controller knows of its peers, and the silent-peer failsafe.

Pure bookkeeping, no I/O. ``PeerLink`` (peers.py) hands received ``PeerState`` messages to
``NeighbourTable.update`` and liveliness departures to ``NeighbourTable.departed``; each
control tick asks ``NeighbourTable.neighbours`` for the arrays ``control_step`` consumes.

Times given to the table (``received_time_s``, ``time_s``, ``now_s``) must all be on one
clock of the *receiver* (local monotonic time, or the receiver's own estimate of swarm time at
reception): staleness is measured from when a state arrived, never from the sender's
``time_s``, so that it does not depend on clock agreement between aircraft.

Ordering
    The highest ``seq`` per vehicle wins. An older or duplicate ``seq`` is ignored and counted.
    A restarted agent starts counting again from a low ``seq``; after its liveliness token went
    away (``departed``) the next state is accepted if either its ``seq`` or its ``time_s``
    (swarm time base) is newer than the last one held, so a restart is picked up while a late
    message from before the departure is still ignored. A state claiming our own vehicle id is
    rejected and counted (two agents configured with the same id).

Range
    The view holds only peers whose last known *vehicle* position is within ``comm_range_m`` of
    our own position (distance <= R), ghosts included. Peers outside are kept in the table.

Silent-peer failsafe
    An aircraft whose agent stopped (crashed, frozen, lost its link) is still in the air. Its
    autopilot keeps the last setpoint until it lapses and then flies to its GUIDED target
    point and loiters there: the *loiter point* the agent kept under its aircraft and shared
    (``PeerState.loiter_point_m``). Its auxiliary system is no longer maintained, so the last
    auxiliary position it sent describes nothing any more. Therefore a peer that is *stale*
    (no accepted state for more than ``stale_after_s``) or *departed* (liveliness token gone)
    becomes a **ghost**:

    * its auxiliary in the view is placed at the peer's last reported loiter point (its
      vehicle position if it held none) and stays there until the peer is heard again;
    * it is never dropped by age: an aircraft in the air is never simply forgotten. The view
      marks it (``ghost``), reports its age (``ages_s``), and ``stats()`` counts transitions;
    * a fresh state (accepted by the ordering rule above) makes it a normal neighbour again.

    A peer that is still heard but says its aircraft is not following its auxiliary
    (``GHOST_STATUS``: ``TELEMETRY_STALE``, ``AUTOPILOT_LINK_LOST`` or ``CLOCK_FAULT`` in its
    status: the agent is not commanding, the autopilot is on its last setpoint until it lapses)
    is in the same physical situation and is treated the same way, until a state without those
    flags arrives.

    Why this keeps separation: the controller keeps our auxiliary at least r_alpha from every
    neighbour auxiliary, here the ghost point, and our aircraft stays within r_B of our
    auxiliary, so our aircraft stays at least r_alpha - r_B from the ghost point. The ghost
    aircraft stays within ``ghost_stray_m`` of that point. Separation r is therefore kept as
    long as that is <= r_alpha - r - max r_B (at least max r_B, by the parameter rule
    r_alpha >= r + 2 max r_B); ``check_ghost_margin`` checks it, for ``swarm-sim check`` with
    the simulated autopilot's, and at agent start-up with what the real autopilot says
    (docs/zenoh.md, "Neighbour table").

    Limits of the argument, for whoever sets the parameters: (1) during the first
    ``stale_after_s`` after the last message the frozen auxiliary is still used, and the silent
    aircraft may already be up to r_B + v * stale_after_s from it; (2) when a peer turns into a
    ghost its auxiliary moves by up to r_B + v * t_reposition (from its last auxiliary to its
    loiter point), so our auxiliary can momentarily be that much closer to the ghost point and
    the avoidance term has to push it back out. Both windows are short.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from swarm_agent.config.errors import Violation
from swarm_agent.core.params import RULE_TOLERANCE, SwarmGeometry
from swarm_agent.messages import PeerState, PeerStatus

# Status flags with which the sender tells that its aircraft does not follow its auxiliary.
GHOST_STATUS = PeerStatus.TELEMETRY_STALE | PeerStatus.AUTOPILOT_LINK_LOST | PeerStatus.CLOCK_FAULT
_GHOST_BITS = int(GHOST_STATUS)  # as an int: IntFlag's & builds a flag, a microsecond a state


def ghost_margin_m(geometry: SwarmGeometry, max_r_b_m: float) -> float:
    """How far a silent aircraft may stray from its ghost point with separation r still kept:
    r^alpha - r - max r_B (every other aircraft keeps r^alpha - r_B from that point)."""
    return geometry.r_alpha_m - geometry.safe_distance_m - max_r_b_m


def ghost_stray_m(speed_m_s: float, lapse_s: float, reposition_period_s: float, loiter_radius_m: float,
                  turn_radius_m: float) -> float:
    """How far a silent aircraft may get from its ghost point, the GUIDED target point its agent
    last set under it: that point is up to ``reposition_period_s`` old, the aircraft flies
    ``lapse_s`` more on its last setpoint at ``speed_m_s``, then turns back (a turn of at least
    ``turn_radius_m``, the bank limit's, takes it up to two turn radii further out) or joins its
    loiter of ``loiter_radius_m`` (the radius flown):
    ``v (t_lapse + t_reposition) + max(loiter radius, 2 turn radii)``. On ArduPlane 4.6.3 the
    largest distance measured after a lapse was 175 m against this bound's 185 m (22 m/s,
    loiter 80 m flown at 92 m, 1 s period), 193 m against 254 m with a 150 m loiter."""
    return speed_m_s * (lapse_s + reposition_period_s) + max(loiter_radius_m, 2.0 * turn_radius_m)


def check_ghost_margin(geometry: SwarmGeometry, max_r_b_m: float, who: str, speed_m_s: float,
                       lapse_s: float, reposition_period_s: float, loiter_radius_m: float,
                       turn_radius_m: float) -> list[Violation]:
    """A warning when ``who``, once silent, could stray further from its ghost point than
    ``ghost_margin_m`` (``ghost_stray_m``). A value that is not a number >= 0 (an autopilot's
    parameter can be anything) is warned of too: the margin cannot be checked."""
    margin = ghost_margin_m(geometry, max_r_b_m)
    values = {"speed_m_s": speed_m_s, "lapse_s": lapse_s, "reposition_period_s": reposition_period_s,
              "loiter_radius_m": loiter_radius_m, "turn_radius_m": turn_radius_m}
    bad = [f"{name} = {value!r}" for name, value in values.items() if math.isnan(value) or value < 0.0]
    if bad:
        text = f"{who}: {', '.join(bad)}: the ghost margin ({margin:.4g} m) cannot be checked"
        return [Violation("ghost_margin", text, severity="warn")]
    stray = ghost_stray_m(speed_m_s, lapse_s, reposition_period_s, loiter_radius_m, turn_radius_m)
    if stray <= margin * (1.0 + RULE_TOLERANCE):
        return []
    return [Violation(
        "ghost_margin",
        f"{who}: once silent it may stray v (t_lapse + t_reposition) + max(loiter radius, 2 turn radii) = "
        f"{speed_m_s:g} m/s x ({lapse_s:g} + {reposition_period_s:g}) s + max({loiter_radius_m:.4g}, "
        f"2 x {turn_radius_m:.4g}) m = {stray:.4g} m from its ghost point, more than r_alpha - r - max r_B = "
        f"{margin:.4g} m: separation from it is not guaranteed while its agent is silent",
        severity="warn",
    )]


@dataclass(frozen=True)
class NeighbourView:
    """The neighbours in range at one instant, as arrays for the controller (sorted by id)."""

    aux_position_m: np.ndarray  # (M, 2) auxiliary positions; the ghost point for ghosts
    vehicle_ids: np.ndarray  # (M,) int64
    ages_s: np.ndarray  # (M,) time since the last accepted state
    ghost: np.ndarray  # (M,) bool
    position_m: np.ndarray  # (M, 2) last reported vehicle positions
    status: np.ndarray  # (M,) int64 PeerStatus flags of the last accepted state

    def __len__(self) -> int:
        return int(self.vehicle_ids.shape[0])


@dataclass
class _Peer:
    state: PeerState
    received_time_s: float
    departed: bool = False
    departed_time_s: float | None = None  # when the liveliness token went away
    ghost: bool = False


_COUNTERS = (
    "accepted",  # states taken into the table
    "old_seq",  # older or duplicate seq, ignored
    "own_id",  # a peer claiming our own vehicle id
    "ghost_transitions",  # normal -> ghost (stale, departed, or GHOST_STATUS flags)
    "revived",  # ghost -> normal on a fresh state without GHOST_STATUS flags
    "restarts",  # a departed peer came back with a lower seq (new agent instance)
    "departures",  # departed() calls for known peers
    "departures_unknown",  # departed() for a peer never heard (nothing to keep)
)


@dataclass
class NeighbourTable:
    own_id: int
    comm_range_m: float
    stale_after_s: float = 0.5
    _peers: dict[int, _Peer] = field(default_factory=dict, init=False, repr=False)
    _counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(_COUNTERS, 0), init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.comm_range_m) and self.comm_range_m > 0.0):
            raise ValueError(f"comm_range_m must be finite and > 0, got {self.comm_range_m}")
        if not (math.isfinite(self.stale_after_s) and self.stale_after_s > 0.0):
            raise ValueError(f"stale_after_s must be finite and > 0, got {self.stale_after_s}")

    # -- input -------------------------------------------------------------------------------

    def update(self, state: PeerState, received_time_s: float) -> bool:
        """Take a received state; False (and counted) if it is ignored."""
        if state.vehicle_id == self.own_id:
            self._counts["own_id"] += 1
            return False
        flagged = bool(int(state.status) & _GHOST_BITS)
        peer = self._peers.get(state.vehicle_id)
        if peer is None:
            peer = self._peers[state.vehicle_id] = _Peer(state, received_time_s)
            self._set_ghost(peer, flagged)
            self._counts["accepted"] += 1
            return True
        newer_seq = state.seq > peer.state.seq
        restarted = peer.departed and not newer_seq and state.time_s > peer.state.time_s
        if not (newer_seq or restarted):
            self._counts["old_seq"] += 1
            return False
        if restarted:
            self._counts["restarts"] += 1
        if peer.ghost and not flagged:
            self._counts["revived"] += 1
        peer.state = state
        peer.received_time_s = received_time_s
        peer.departed = False
        peer.departed_time_s = None
        self._set_ghost(peer, flagged)
        self._counts["accepted"] += 1
        return True

    def departed(self, vehicle_id: int, time_s: float) -> None:
        """The peer's liveliness token went away: it becomes a ghost at once."""
        if vehicle_id == self.own_id:
            return
        peer = self._peers.get(vehicle_id)
        if peer is None:
            self._counts["departures_unknown"] += 1
            return
        self._counts["departures"] += 1
        peer.departed = True
        peer.departed_time_s = time_s
        self._set_ghost(peer, True)

    # -- output ------------------------------------------------------------------------------

    def neighbours(self, now_s: float, own_position_m: Sequence[float] | np.ndarray) -> NeighbourView:
        """The peers within comm_range_m of own_position_m, ghosts placed at their ghost point."""
        own = np.asarray(own_position_m, dtype=float).reshape(2)
        ids, aux, pos, ages, ghost, status = [], [], [], [], [], []
        for vid in sorted(self._peers):
            peer = self._peers[vid]
            age = now_s - peer.received_time_s
            # sticky: only an accepted state (update) turns a ghost back into a neighbour
            is_ghost = peer.ghost or peer.departed or age > self.stale_after_s
            self._set_ghost(peer, is_ghost)
            p = peer.state.position_m
            if math.hypot(p[0] - own[0], p[1] - own[1]) > self.comm_range_m:
                continue
            ids.append(vid)
            pos.append(p)
            aux.append(peer.state.ghost_point_m if is_ghost else peer.state.aux_position_m)
            ages.append(age)
            ghost.append(is_ghost)
            status.append(int(peer.state.status))
        return NeighbourView(
            aux_position_m=np.array(aux, dtype=float).reshape(-1, 2),
            vehicle_ids=np.array(ids, dtype=np.int64),
            ages_s=np.array(ages, dtype=float),
            ghost=np.array(ghost, dtype=bool),
            position_m=np.array(pos, dtype=float).reshape(-1, 2),
            status=np.array(status, dtype=np.int64),
        )

    def stats(self) -> dict[str, int]:
        """Counters, plus the current number of known peers and of ghosts among them."""
        out = dict(self._counts)
        out["peers"] = len(self._peers)
        out["ghosts"] = sum(p.ghost for p in self._peers.values())
        return out

    def known_ids(self) -> list[int]:
        return sorted(self._peers)

    def last_state(self, vehicle_id: int) -> PeerState | None:
        peer = self._peers.get(vehicle_id)
        return None if peer is None else peer.state

    # -- internals ---------------------------------------------------------------------------

    def _set_ghost(self, peer: _Peer, ghost: bool) -> None:
        if ghost and not peer.ghost:
            self._counts["ghost_transitions"] += 1
        peer.ghost = ghost


__all__ = ["GHOST_STATUS", "NeighbourTable", "NeighbourView", "check_ghost_margin", "ghost_margin_m", "ghost_stray_m"]
