"""The launcher's view of a simulated swarm over Zenoh: ground truth, shared states, liveliness.

One session, three subscribers (keys in ``swarm_agent.messages``): the SITLs' true states,
every state the agents share (with or without area cells) and the agents' liveliness tokens. Every sample is kept. Callbacks only append the payload (in a 50-aircraft
swarm that is 2,000 a second); readers decode what is new under a lock, once, and return copies.
"""

from __future__ import annotations

import mmap
import threading
from collections import Counter, defaultdict

import numpy as np

from sim_bridge.sitl.truth import TRUTH_SIZE, TruthState, truth_header_error, truth_records
from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import (
    PEER_STATE_SIZE,
    SIGNED_PEER_STATE_SIZE,
    PeerState,
    PeerStateError,
    alive_prefix,
    all_states_key_expr,
    all_truth_key_expr,
    decode_peer_state,
    vehicle_id_of_key,
)
from swarm_agent.security.peer_auth import PeerVerifier


class RecordLog:
    """Records of one size, appended into blocks of ``block_bytes`` mapped from the system (anonymous
    ``mmap``), never moved and given back whole.

    A buffer grown by appending is reallocated as it grows, and blocks taken from the C heap sit
    between the heap's short-lived allocations: either way the heap keeps holes it does not give
    back. Over 20 simulated minutes of loop8 under faults the launcher's allocator came to hold
    6 MB more free memory while its record grew 23 MB (``mallinfo2``, docs/faults.md "Soak,
    measured"). A mapped block is resident only as far as it is written."""

    def __init__(self, record_size: int, block_bytes: int = 1 << 20):
        self.record_size = record_size
        self._block_bytes = record_size * max(1, block_bytes // record_size)
        self._blocks: list[mmap.mmap] = []
        self._fill = self._block_bytes  # the last block is full: the next record opens one

    def append(self, record: bytes) -> None:
        if len(record) != self.record_size:
            raise ValueError(f"a record of {len(record)} bytes in a log of {self.record_size}-byte records")
        if self._fill == self._block_bytes:
            self._blocks.append(mmap.mmap(-1, self._block_bytes))
            self._fill = 0
        self._blocks[-1][self._fill:self._fill + self.record_size] = record
        self._fill += self.record_size

    def __len__(self) -> int:
        return (len(self._blocks) * self._block_bytes - (self._block_bytes - self._fill)) // self.record_size

    def records(self) -> list[bytes]:
        """Every record, in the order appended."""
        size = self.record_size
        joined = self.joined()
        return [joined[i:i + size] for i in range(0, len(joined), size)]

    def joined(self) -> bytes:
        """Every record, in the order appended, back to back."""
        return b"".join(block[:self._fill if k == len(self._blocks) - 1 else self._block_bytes]
                        for k, block in enumerate(self._blocks))

    def resident_bytes(self) -> int:
        """The memory its records take: its full blocks, and the pages of the last written so far."""
        if not self._blocks:
            return 0
        last = -(-self._fill // mmap.PAGESIZE) * mmap.PAGESIZE
        return (len(self._blocks) - 1) * self._block_bytes + last


class SwarmObserver:
    """A Zenoh session that watches a swarm without taking part in it: the launcher's recorder
    (``SwarmRun``, docs/architecture.md "A swarm run") and a live viewer's source
    (``sim_bridge/view/live.py``, docs/view.md).

    ``open()`` declares three subscribers on ``swarm_id``'s keys (``swarm_agent.messages``,
    docs/zenoh.md "Keys"): the SITLs' ground truth (``TruthState``, docs/zenoh.md "Ground
    truth"), every state the agents share (with or without area cells) and the agents'
    liveliness tokens (with history: tokens declared before it opened count too). ``add_truth``
    takes ground truth that comes another way, the real firmware's SIM_STATE
    (``sim_bridge/firmware/truth.py``).

    Every sample is kept, for the record, as its encoding. The callbacks only append the
    payload, without decoding it or calling Zenoh (in a 50-aircraft swarm that is 2,000 a
    second); the readers take what is new under the lock: a truth sample's version and size are
    checked and it is logged as it came, and only the latest of each aircraft is decoded
    (``latest_truth``); a state is decoded (and verified) once and logged, the latest kept
    (``latest_state``). ``truth_records_of`` reads one aircraft's truth log as one array (the
    record); ``truth_of``, ``states_of`` (one aircraft) and ``truth``, ``states`` (all) decode
    the logs when asked. With ``history`` off only
    the latest are kept. What does not decode is counted in ``dropped`` by
    reason. With a ``verifier`` (the launcher gives it one when a run with ``[security] peer_auth``
    has a router, which others may join) only states signed by their own vehicle's key in the
    roster, each newer than the last, are recorded (``PeerVerifier.admit``
    one state at a time, its time window skipped); the others are counted in ``dropped`` too.

    The launcher reads it for readiness (``latest_truth``, ``latest_state``, ``alive``), for the
    run's simulated time (the SITLs' latest truth) and for the record (``truth``, ``states``).
    """

    def __init__(self, settings: ZenohSettings, swarm_id: str, verifier: PeerVerifier | None = None,
                 history: bool = True):
        self.settings = settings
        self.swarm_id = swarm_id
        self._history = history  # False: only the latest of each aircraft (a viewer attached for hours)
        self._verifier = verifier  # with one, only states signed by their vehicle are recorded
        self._lock = threading.Lock()
        self._truth_raw: list[bytes] = []  # appended by the callback, decoded by readers
        self._states_raw: list[bytes] = []
        # every sample checked, kept as its encoding (80 and 60 bytes a sample, where the decoded
        # objects take ten times that: an hour of eight aircraft is 60 MB, not 800), the latest decoded
        self._truth_log: dict[int, RecordLog] = defaultdict(lambda: RecordLog(TRUTH_SIZE))
        self._state_log: dict[int, RecordLog] = defaultdict(lambda: RecordLog(PEER_STATE_SIZE))
        self._latest_truth: dict[int, TruthState] = {}
        self._latest_state: dict[int, PeerState] = {}
        self._alive: set[int] = set()
        self.dropped: Counter[str] = Counter()
        self._session = None
        self._handles: list = []

    def open(self) -> "SwarmObserver":
        import zenoh

        zenoh.init_log_from_env_or("error")
        self._session = zenoh.open(build_zenoh_config(self.settings))
        self._handles = [
            self._session.declare_subscriber(all_truth_key_expr(self.swarm_id), self._on_truth),
            self._session.declare_subscriber(all_states_key_expr(self.swarm_id), self._on_state),
            self._session.liveliness().declare_subscriber(f"{alive_prefix(self.swarm_id)}*", self._on_alive,
                                                          history=True),
        ]
        return self

    def close(self) -> None:
        for handle in self._handles:
            try:
                handle.undeclare()
            except Exception:  # closing must not fail on a half-open session
                pass
        self._handles = []
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> "SwarmObserver":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- callbacks (short, no zenoh calls) ---------------------------------------------

    def _on_truth(self, sample) -> None:
        self._truth_raw.append(sample.payload.to_bytes())  # list.append is atomic

    def _on_state(self, sample) -> None:
        self._states_raw.append(sample.payload.to_bytes())

    def _decode_new(self) -> None:
        """Decode what arrived since the last read; the caller holds the lock."""
        raw, n = self._truth_raw, len(self._truth_raw)
        if n:
            newest: dict[int, bytes] = {}  # only the latest of each aircraft is decoded
            for data in raw[:n]:
                if truth_header_error(data) is not None:
                    self.dropped["truth"] += 1
                    continue
                sysid = data[1]
                if self._history:
                    self._truth_log[sysid].append(data)
                newest[sysid] = data
            for sysid, data in newest.items():
                self._latest_truth[sysid] = TruthState.decode(data)
            del raw[:n]
        raw, n = self._states_raw, len(self._states_raw)
        if n:
            for data in raw[:n]:
                try:
                    state = self._decode_state(data)
                except PeerStateError as exc:
                    self.dropped[exc.reason] += 1
                    continue
                if state is not None:
                    if self._history:
                        self._state_log[state.vehicle_id].append(data[:PEER_STATE_SIZE])
                    self._latest_state[state.vehicle_id] = state
            del raw[:n]

    def _keep_truth(self, truth: TruthState, data: bytes) -> None:
        if self._history:
            self._truth_log[truth.sysid].append(data)
        self._latest_truth[truth.sysid] = truth

    def _decode_state(self, data: bytes) -> PeerState | None:
        if self._verifier is None:  # a signed state's signature is not checked: its state is taken
            return decode_peer_state(data[:PEER_STATE_SIZE] if len(data) == SIGNED_PEER_STATE_SIZE else data)
        if len(data) != SIGNED_PEER_STATE_SIZE:
            raise PeerStateError("unsigned" if len(data) == PEER_STATE_SIZE else "size", f"{len(data)} bytes")
        state = decode_peer_state(data[:PEER_STATE_SIZE])
        # one at a time: the per-tick verification budget is the agents' concern, not a recorder's
        admitted = self._verifier.admit([(state, data)], None, self._count_drop)
        return admitted[0] if admitted else None

    def _count_drop(self, reason: str) -> None:
        self.dropped[reason] += 1

    def _on_alive(self, sample) -> None:
        vid = vehicle_id_of_key(str(sample.key_expr))
        if vid is None:
            self.dropped["alive_key"] += 1
            return
        import zenoh

        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._alive.discard(vid)
            else:
                self._alive.add(vid)

    def add_truth(self, truth: TruthState) -> None:
        """Ground truth that comes another way than Zenoh (the real firmware's SIM_STATE)."""
        with self._lock:
            self._keep_truth(truth, truth.encode())

    # --- readers -----------------------------------------------------------------------

    def truth_of(self, sysid: int) -> list[TruthState]:
        """Every truth sample of one aircraft, decoded now."""
        with self._lock:
            self._decode_new()
            log = self._truth_log[sysid].records() if sysid in self._truth_log else []
        return [TruthState.decode(data) for data in log]

    def truth_records_of(self, sysid: int) -> np.ndarray:
        """Every truth sample of one aircraft as one ``TRUTH_DTYPE`` array (``sitl.truth``), read at
        once: what the record takes, an aircraft at a time."""
        with self._lock:
            self._decode_new()
            joined = self._truth_log[sysid].joined() if sysid in self._truth_log else b""
        return truth_records(joined)

    def states_of(self, vehicle_id: int) -> list[PeerState]:
        """Every state one agent shared that was recorded, decoded now."""
        with self._lock:
            self._decode_new()
            log = self._state_log[vehicle_id].records() if vehicle_id in self._state_log else []
        return [decode_peer_state(data) for data in log]

    def truth(self) -> dict[int, list[TruthState]]:
        with self._lock:
            self._decode_new()
            ids = list(self._truth_log)
        return {k: self.truth_of(k) for k in ids}

    def states(self) -> dict[int, list[PeerState]]:
        with self._lock:
            self._decode_new()
            ids = list(self._state_log)
        return {k: self.states_of(k) for k in ids}

    def kept_bytes(self) -> int:
        """What the record holds: the memory of the logs of every truth sample and state kept
        (``RecordLog.resident_bytes``: the pages written)."""
        with self._lock:
            return sum(log.resident_bytes() for log in (*self._truth_log.values(), *self._state_log.values()))

    def latest_truth(self, sysid: int) -> TruthState | None:
        with self._lock:
            self._decode_new()
            return self._latest_truth.get(sysid)

    def latest_state(self, vehicle_id: int) -> PeerState | None:
        with self._lock:
            self._decode_new()
            return self._latest_state.get(vehicle_id)

    def alive(self) -> frozenset[int]:
        with self._lock:
            return frozenset(self._alive)
