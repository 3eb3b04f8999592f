"""The launcher's view of a simulated swarm over Zenoh: ground truth, shared states, liveliness.

One session, three subscribers (keys in ``swarm_agent.messages``): the SITLs' true states,
every state the agents share (with or without area cells) and the agents' liveliness tokens. Every sample is kept. Callbacks only append the payload (in a 50-aircraft
swarm that is 2,000 a second); readers decode what is new under a lock, once, and return copies.
"""

from __future__ import annotations

import threading
from collections import Counter, defaultdict

from sim_bridge.sitl.truth import TruthState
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

    Every sample is kept, for the record. The callbacks only append the payload, without
    decoding it or calling Zenoh (in a 50-aircraft swarm that is 2,000 a second); the readers
    (``truth``, ``states``, ``latest_truth``, ``latest_state``, ``alive``) decode what is new
    under the lock, once, and return copies. What does not decode is counted in ``dropped`` by
    reason. With a ``verifier`` (``[security] peer_auth`` on) only states signed by their own
    vehicle's key in the roster, each newer than the last, are recorded (``PeerVerifier.admit``
    one state at a time, its time window skipped); the others are counted in ``dropped`` too.

    The launcher reads it for readiness (``latest_truth``, ``latest_state``, ``alive``), for the
    run's simulated time (the SITLs' latest truth) and for the record (``truth``, ``states``).
    """

    def __init__(self, settings: ZenohSettings, swarm_id: str, verifier: PeerVerifier | None = None):
        self.settings = settings
        self.swarm_id = swarm_id
        self._verifier = verifier  # with one, only states signed by their vehicle are recorded
        self._lock = threading.Lock()
        self._truth_raw: list[bytes] = []  # appended by the callback, decoded by readers
        self._states_raw: list[bytes] = []
        self._truth: dict[int, list[TruthState]] = defaultdict(list)
        self._states: dict[int, list[PeerState]] = defaultdict(list)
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
            for data in raw[:n]:
                try:
                    truth = TruthState.decode(data)
                except ValueError:
                    self.dropped["truth"] += 1
                    continue
                self._truth[truth.sysid].append(truth)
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
                    self._states[state.vehicle_id].append(state)
            del raw[:n]

    def _decode_state(self, data: bytes) -> PeerState | None:
        if self._verifier is None:
            return decode_peer_state(data)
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
            self._truth[truth.sysid].append(truth)

    # --- readers -----------------------------------------------------------------------

    def truth(self) -> dict[int, list[TruthState]]:
        with self._lock:
            self._decode_new()
            return {k: list(v) for k, v in self._truth.items()}

    def states(self) -> dict[int, list[PeerState]]:
        with self._lock:
            self._decode_new()
            return {k: list(v) for k, v in self._states.items()}

    def latest_truth(self, sysid: int) -> TruthState | None:
        with self._lock:
            self._decode_new()
            samples = self._truth.get(sysid)
            return samples[-1] if samples else None

    def latest_state(self, vehicle_id: int) -> PeerState | None:
        with self._lock:
            self._decode_new()
            samples = self._states.get(vehicle_id)
            return samples[-1] if samples else None

    def alive(self) -> frozenset[int]:
        with self._lock:
            return frozenset(self._alive)
