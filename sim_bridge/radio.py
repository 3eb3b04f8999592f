"""Simulated radio between vehicles: range limit, loss, latency and jitter, all seeded.

Loss and jitter are drawn from a counter-based hash of (seed, receiver, sender, sequence
number), not from a stateful generator, so that the batch simulator (arrays of links) and the
multi-process swarm (one message at a time) make the *same* decision for the same message, in
any order, without sharing state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from swarm_agent.config.errors import Violation, settings_from_dict


@dataclass(frozen=True)
class RadioParams:
    """Link model. ``range_m = None`` means the scenario's communication range R."""

    range_m: float | None = None
    loss_probability: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0  # extra latency, uniform in [0, jitter_s)
    seed: int = 0
    max_age_s: float = 1.0  # older peer information is dropped (neighbour table staleness)

    @property
    def ideal(self) -> bool:
        return self.loss_probability == 0.0 and self.latency_s == 0.0 and self.jitter_s == 0.0

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "radio") -> "RadioParams":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "radio") -> list[Violation]:
        out = []

        def bad(name, rule, text):
            out.append(Violation(rule, f"{where}.{name}: {text}, got {getattr(self, name)!r}"))

        def finite(x):
            return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

        if self.range_m is not None and not (finite(self.range_m) and self.range_m > 0):
            bad("range_m", "positive", "must be > 0")
        if not (finite(self.loss_probability) and 0.0 <= self.loss_probability < 1.0):
            bad("loss_probability", "probability", "must be in [0, 1)")
        for name in ("latency_s", "jitter_s"):
            if not (finite(getattr(self, name)) and getattr(self, name) >= 0.0):
                bad(name, "non_negative", "must be >= 0")
        if not finite(self.max_age_s) or (finite(self.latency_s) and finite(self.jitter_s)
                                          and self.max_age_s <= self.latency_s + self.jitter_s):
            bad("max_age_s", "max_age", "must exceed latency_s + jitter_s")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad("seed", "seed", "must be a non-negative integer")
        return out


def add_radio_overrides(parser) -> None:
    """The command line's overrides of the ``[radio]`` table (``swarm-sim batch`` and ``run``, the
    simulated agent), read back by ``radio_with_overrides``."""
    parser.add_argument("--loss", type=float, help="peer message loss probability")
    parser.add_argument("--latency", type=float, help="peer message latency in ms")
    parser.add_argument("--jitter", type=float, help="extra uniform peer latency in ms")
    parser.add_argument("--seed", type=int, help="seed of the radio's loss and jitter")


def radio_with_overrides(table: Mapping[str, Any], args) -> RadioParams:
    """The ``[radio]`` table with the overrides ``args`` carries (``add_radio_overrides``), validated."""
    raw = dict(table)
    given = {"loss_probability": args.loss, "seed": args.seed,
             "latency_s": None if args.latency is None else args.latency / 1e3,
             "jitter_s": None if args.jitter is None else args.jitter / 1e3}
    raw.update({k: v for k, v in given.items() if v is not None})
    return RadioParams.from_dict(raw)


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_LOW_32 = np.uint64(0xFFFFFFFF)
_U53 = 1.0 / 9007199254740992.0  # 2**-53: a 53-bit integer onto [0, 1)
LOSS_STREAM, JITTER_STREAM = np.uint64(1), np.uint64(2)


def _splitmix64(x):
    """SplitMix64's finaliser of a np.uint64 or a uint64 array (numba compiles it too: it wraps
    as C does)."""
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * _MIX_1
    x = (x ^ (x >> np.uint64(27))) * _MIX_2
    return x ^ (x >> np.uint64(31))


def hashed_key_uniform(base, receiver_id, sender_id, seq, stream):
    """U[0, 1) of (seed & 2**32-1, receiver, sender, seq, stream), all np.uint64 or uint64
    arrays: ``hashed_uniform``'s arithmetic, which the batch simulator's compiled kernel calls
    on scalars."""
    return link_uniform(link_key(base, receiver_id, sender_id, stream), seq)


def link_key(base, receiver_id, sender_id, stream):
    """The part of ``hashed_key_uniform``'s key that a link's stream keeps for every seq: three of
    its four rounds, which the compiled kernel computes once for a run of steps."""
    key = _splitmix64(base ^ (stream << np.uint64(40)))
    key = _splitmix64(key ^ receiver_id)
    return _splitmix64(key ^ (sender_id << np.uint64(16)))


def link_uniform(key, seq):
    """``hashed_key_uniform`` of message ``seq`` from its link's ``link_key``."""
    return (_splitmix64(key ^ seq) >> np.uint64(11)) * _U53


_M64 = 0xFFFFFFFFFFFFFFFF


_GOLDEN_INT, _MIX_1_INT, _MIX_2_INT = int(_GOLDEN), int(_MIX_1), int(_MIX_2)


def _splitmix64_int(x: int) -> int:
    """``_splitmix64`` for one Python int: the live radio's per-message path, no numpy."""
    x = (x + _GOLDEN_INT) & _M64
    x = ((x ^ (x >> 30)) * _MIX_1_INT) & _M64
    x = ((x ^ (x >> 27)) * _MIX_2_INT) & _M64
    return x ^ (x >> 31)


def hashed_uniform(seed, receiver_id, sender_id, seq, stream: int) -> np.ndarray:
    """Deterministic U[0, 1) per (seed, receiver, sender, seq, stream), element-wise: the same
    draw in any order and in any company."""
    r = np.asarray(receiver_id, dtype=np.uint64)
    s = np.asarray(sender_id, dtype=np.uint64)
    q = np.asarray(seq, dtype=np.int64).astype(np.uint64)
    base = np.asarray(seed, dtype=np.uint64) & _LOW_32
    with np.errstate(over="ignore"):
        return np.asarray(hashed_key_uniform(base, r, s, q, np.uint64(stream)), dtype=np.float64)


class LinkModel:
    """Per-message fate: delivered or lost, and its latency."""

    def __init__(self, params: RadioParams):
        self.params = params
        self._seed = np.uint64(params.seed & 0xFFFFFFFF)

    def _uniform(self, receiver_id, sender_id, seq, stream: int, seed=None) -> np.ndarray:
        """``hashed_uniform`` with the model's seed, or ``seed`` per link (independent swarms
        flown in one set of arrays, each with its own radio)."""
        return hashed_uniform(self._seed if seed is None else seed, receiver_id, sender_id, seq, stream)

    def uniform_one(self, receiver_id: int, sender_id: int, seq: int, stream: int) -> float:
        """``_uniform`` for one message, bit for bit (seq taken modulo 2**64 as the cast does)."""
        key = _splitmix64_int(int(self._seed) ^ (stream << 40))
        key = _splitmix64_int(key ^ receiver_id)
        key = _splitmix64_int(key ^ ((sender_id << 16) & _M64))
        key = _splitmix64_int(key ^ (seq & _M64))
        return (key >> 11) * _U53

    def delivered_one(self, receiver_id: int, sender_id: int, seq: int) -> bool:
        p = self.params.loss_probability
        return p == 0.0 or self.uniform_one(receiver_id, sender_id, seq, int(LOSS_STREAM)) >= p

    def latency_one_s(self, receiver_id: int, sender_id: int, seq: int) -> float:
        jitter = self.params.jitter_s
        if jitter == 0.0:
            return self.params.latency_s
        return self.params.latency_s + jitter * self.uniform_one(receiver_id, sender_id, seq, int(JITTER_STREAM))

    def delivered(self, receiver_id, sender_id, seq, seed=None) -> np.ndarray:
        """True where the message ``seq`` from ``sender_id`` reaches ``receiver_id``."""
        if self.params.loss_probability == 0.0:
            return np.ones(np.broadcast(receiver_id, sender_id, seq).shape, dtype=bool)
        return self._uniform(receiver_id, sender_id, seq, LOSS_STREAM, seed) >= self.params.loss_probability

    def latency_s(self, receiver_id, sender_id, seq, seed=None) -> np.ndarray:
        """Latency of each message: latency_s plus uniform jitter."""
        base = np.full(np.broadcast(receiver_id, sender_id, seq).shape, self.params.latency_s)
        if self.params.jitter_s == 0.0:
            return base
        return base + self.params.jitter_s * self._uniform(receiver_id, sender_id, seq, JITTER_STREAM, seed)

    def in_range(self, distance_m: np.ndarray, default_range_m: float) -> np.ndarray:
        """Range limit on the true distance between the two vehicles."""
        limit = default_range_m if self.params.range_m is None else self.params.range_m
        return np.asarray(distance_m) <= limit


_AGES_PER_BLOCK = 4  # DelayedNeighbourView.heard: ages judged together; a lossy radio's links mostly need 1-3


class DelayedNeighbourView:
    """What each receiver last heard from each sender, for the batch simulator's arrays.

    Every vehicle broadcasts its state every ``publish_every`` steps (sequence number = step
    index). For a link (i <- j) at step k the receiver holds the newest message m <= k that was
    delivered and has arrived (m*dt + latency(m) <= k*dt) - exactly what a neighbour table
    keeping the highest sequence number would hold. ``seeds`` (one per row) give each
    independent swarm its own radio draws.

    Without ``ghost_after_s`` a message older than ``max_age_s`` is forgotten. With it, the
    links follow the agent's neighbour table (``swarm_agent.core.neighbours``): a sender whose
    newest state is older than ``ghost_after_s`` is a *ghost* at the loiter point that state
    carried, and is never dropped by age (beyond the view's depth, at the loiter point it last
    published). ``silence`` stops a sender's states, as a dead agent's.
    """

    def __init__(self, link: LinkModel, n: int, dt_s: float, ids: np.ndarray, seeds: np.ndarray | None = None,
                 publish_every: int = 1, ghost_after_s: float | None = None):
        self.link = link
        self.dt_s = dt_s
        self.ids = np.asarray(ids, dtype=np.int64)
        self.seeds = None if seeds is None else np.asarray(seeds, dtype=np.uint64)
        self.publish_every = publish_every
        self.ghost_after_s = ghost_after_s
        self.depth = int(math.ceil(link.params.max_age_s / dt_s)) + 1
        self._history = np.zeros((self.depth, n, 2))
        self._loiter = np.zeros((self.depth, n, 2))
        self._last_loiter = np.zeros((n, 2))
        self._last_seq = np.full(n, np.iinfo(np.int64).max)  # a silenced sender's last state
        self.stale_links = 0  # link-steps with nothing usable within max_age
        self.heard_links = 0
        self.ghost_links = 0  # link-steps that used a ghost

    def publish(self, step: int, aux_position: np.ndarray, loiter_point: np.ndarray | None = None) -> None:
        if step % self.publish_every == 0:
            self._history[step % self.depth] = aux_position
            if loiter_point is not None:
                live = step <= self._last_seq
                self._loiter[step % self.depth] = loiter_point
                self._last_loiter[live] = loiter_point[live]

    def silence(self, rows: np.ndarray, step: int) -> None:
        """Rows ``rows`` send nothing after ``step``."""
        self._last_seq[rows] = np.minimum(self._last_seq[rows], step)

    def heard(self, step: int, receiver: np.ndarray, sender: np.ndarray):
        """(mask of links with information, the auxiliary positions (ghost points for ghosts)
        heard on them (M', 2), their age in steps (M',), which are ghosts (M',))."""
        m = len(receiver)
        chosen_age = np.full(m, -1, dtype=np.int64)
        pending = np.arange(m)
        r_id, s_id = self.ids[receiver], self.ids[sender]
        seed = None if self.seeds is None else self.seeds[receiver]
        first = int(self.link.params.latency_s // self.dt_s)
        ages = np.arange(first, min(self.depth, step + 1))
        ages = ages[(step - ages) % self.publish_every == 0]
        delayed = bool(self.link.params.jitter_s or self.link.params.latency_s)
        # each link's youngest usable age; ages are judged a block at a time (every draw is its
        # own, so the answer is the one an age at a time gives), most links within the first
        for start in range(0, ages.size, _AGES_PER_BLOCK):
            if pending.size == 0:
                break
            block = ages[start:start + _AGES_PER_BLOCK]
            seq = step - block[None, :]
            r, s = r_id[pending, None], s_id[pending, None]
            link_seed = None if seed is None else seed[pending, None]
            ok = self.link.delivered(r, s, seq, link_seed)
            ok &= seq <= self._last_seq[sender[pending], None]
            if delayed:
                ok &= seq * self.dt_s + self.link.latency_s(r, s, seq, link_seed) <= step * self.dt_s + 1e-12
            hit = ok.any(axis=1)
            chosen_age[pending[hit]] = block[ok[hit].argmax(axis=1)]
            pending = pending[~hit]
        if self.ghost_after_s is not None and step >= self.depth:
            chosen_age[pending] = self.depth  # beyond the view's depth: still a ghost, never dropped
        mask = chosen_age >= 0
        self.stale_links += int(m - mask.sum())
        self.heard_links += int(mask.sum())
        ages = chosen_age[mask]
        slots = (step - ages) % self.depth
        heard = self._history[slots, sender[mask]]
        ghost = np.zeros(ages.shape, dtype=bool)
        if self.ghost_after_s is not None:
            beyond = ages == self.depth
            ghost = beyond | (ages * self.dt_s > self.ghost_after_s + 1e-12)
            points = self._loiter[slots, sender[mask]]
            points[beyond] = self._last_loiter[sender[mask][beyond]]
            heard[ghost] = points[ghost]
            self.ghost_links += int(ghost.sum())
        return mask, heard, ages, ghost


class LiveRadio:
    """The same radio for one agent process: range on the reported true positions, seeded loss
    by (receiver, sender, seq), latency and jitter as a delay line (``swarm_agent.peer_filter``).

    In a simulated swarm the positions peers report are the SITLs' exact positions, so the range
    test uses the true distance, as ``DelayedNeighbourView`` does in the batch simulator.
    """

    def __init__(self, params: RadioParams, own_id: int, comm_range_m: float,
                 outages: Sequence[tuple[int, float, float]] = ()):
        self.link = LinkModel(params)
        self.own_id = own_id
        self.outages = tuple(outages)  # (vehicle, from, to) in swarm time: its link is dead, both ways
        self.range_m = comm_range_m if params.range_m is None else params.range_m
        self._queue: list[tuple[float, int, object]] = []
        self.dropped_range = 0
        self.dropped_loss = 0
        self.dropped_no_own_position = 0
        self.dropped_outage = 0
        self.delivered = 0

    def offer(self, state, own, now_s: float) -> None:
        if own is None:  # no own position yet: the range cannot be decided, so nothing is carried
            self.dropped_no_own_position += 1
            return
        if any(start <= now_s < end and vid in (self.own_id, state.vehicle_id) for vid, start, end in self.outages):
            self.dropped_outage += 1
            return
        d = math.hypot(state.position_m[0] - own.position_m[0], state.position_m[1] - own.position_m[1])
        if d > self.range_m:
            self.dropped_range += 1
            return
        if not self.link.delivered_one(self.own_id, state.vehicle_id, state.seq):
            self.dropped_loss += 1
            return
        arrival = state.time_s + self.link.latency_one_s(self.own_id, state.vehicle_id, state.seq)
        self._queue.append((arrival, state.seq, state))

    def release(self, now_s: float) -> list:
        due = [item for item in self._queue if item[0] <= now_s]
        if not due:
            return []
        self._queue = [item for item in self._queue if item[0] > now_s]
        due.sort(key=lambda item: item[0])
        self.delivered += len(due)
        return [state for _, _, state in due]

    def stats(self) -> dict:
        return {"delivered": self.delivered, "dropped_range": self.dropped_range, "dropped_loss": self.dropped_loss,
                "dropped_no_own_position": self.dropped_no_own_position, "dropped_outage": self.dropped_outage,
                "queued": len(self._queue)}
