"""The Zenoh edge of peer sharing: publish our ``PeerState``, receive the others', liveliness.

Keys and payloads are defined once, in ``swarm_agent.messages`` (docs/zenoh.md).

Area cells (``area_cell_m > 0``): the swarm frame is cut into squares of that side; a vehicle
publishes under the cell its reported position is in (``i = floor(east / side)``, ``j =
floor(north / side)``) and subscribes to its own cell and the eight around it, following itself
as it moves. Zenoh routes a state only to sessions subscribed to its cell, so a peer more than
one cell away costs a receiver nothing, where without cells every agent receives every state of
the swarm. A peer closer than one side always lies in those nine cells: with the side at least
the radio range, the cells only drop what the range limit would drop. The keys per vehicle stay
few (one per cell it flies through).

With a ``signer`` our states go out signed; with a ``verifier`` only signed states of vehicles
in the roster, recent and not seen before, reach the caller (``security/peer_auth.py``).

``PeerLink`` converts between the wire and ``PeerState`` and does nothing else: ordering,
staleness, range and the silent-peer failsafe live in ``neighbours.NeighbourTable``. Every
payload that cannot be trusted is dropped and counted by reason in ``stats()["dropped"]``,
never raised. ``accept`` (the simulated radio in SITL runs) is called on each decoded state;
states it refuses are counted as ``"radio"``.

Shared sessions (simulation only, ``swarm-sim run --agents-per-process K``): the agents of one
process each keep their own ``PeerLink`` (publisher, token, inbox, counters) on one session that
the process opened (``open_session``) and closes. Such a link hears the agents beside it through
that session, as it hears remote ones, and so also hears its own states: an echo of one of its
last publications is counted as ``echoed`` and set aside, while any other state under its own id
is still dropped as ``own_id``. With a ``SharedIntake`` the process receives each state once, in
one subscription, and decodes it once; the intake puts it in the inbox of every link that would
have subscribed to its key, and each link judges it from there by its own rules, as it judges
what its own subscriptions bring.

Sessions: multicast scouting is off and endpoints are explicit (``config/zenoh_settings.py``). Always
close the link (``with PeerLink(...) as link`` or ``try/finally``); as a safety net, links
still open when the interpreter shuts down are closed before Python waits for the callback
threads, which would otherwise keep it alive. Do not fork after ``open()``; start other
processes with ``subprocess`` or the ``spawn`` method.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Callable, Iterable

import zenoh

from swarm_agent.messages import (
    MAX_VEHICLE_ID,
    PEER_STATE_SIZE,
    SIGNED_PEER_STATE_SIZE,
    PeerState,
    PeerStateError,
    all_states_key_expr,
    alive_key,
    alive_prefix,
    area_cell,
    area_state_key,
    decode_peer_state,
    encode_peer_state,
    state_key,
    state_prefix,
    states_key_expr,
    valid_swarm_id,
    vehicle_id_of_key,
)
from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.security.peer_auth import AUTH_DROP_REASONS, PeerSigner, PeerVerifier

log = logging.getLogger("swarm_agent.transport.peers")

MAX_PAYLOAD_BYTES = 4096  # larger payloads are not even copied out of Zenoh: dropped as "size"
DEFAULT_INBOX_SIZE = 1024  # states between two polls; the oldest go first when it overflows
ECHO_MEMORY = 8  # our own last publications recognised when a shared session hands them back

_MAX_CACHED_KEYS = 4096  # bounds the key cache against a sender cycling through keys

# Reasons a received payload is dropped (decode_peer_state reasons first).
DROP_REASONS = (
    "size", "magic", "version", "status", "non_finite", "range", "vehicle_id",  # decoding
    "swarm",  # key outside swarm/<our swarm>/state/
    "key",  # the key's id chunk is not a vehicle id
    "id_mismatch",  # payload id differs from the key's id
    "own_id",  # another sender publishing under our vehicle id
    "radio",  # refused by ``accept``
    *AUTH_DROP_REASONS,  # with a verifier: security/peer_auth.py
)


def open_session(settings: ZenohSettings):
    """A Zenoh session for the links of several agents of one process (``PeerLink(session=...)``)."""
    zenoh.init_log_from_env_or("error")
    return zenoh.open(build_zenoh_config(settings))


def cells_around(cell: tuple[int, int]) -> frozenset[tuple[int, int]]:
    """A cell and its eight neighbours: every cell within one side of a point in ``cell``."""
    i, j = cell
    return frozenset((i + di, j + dj) for di in (-1, 0, 1) for dj in (-1, 0, 1))


# Links still open at interpreter shutdown, closed by the hook below. A strong set: a link
# whose last reference was dropped without close() must still be closed.
_OPEN_LINKS: set["PeerLink"] = set()
_OPEN_LINKS_LOCK = threading.Lock()
_EXIT_HOOK_REGISTERED = False


def _close_open_links() -> None:
    with _OPEN_LINKS_LOCK:
        links = list(_OPEN_LINKS)
    for link in links:
        link.close()


def _register_exit_hook() -> None:
    # threading._register_atexit runs before the interpreter joins non-daemon threads (the
    # Zenoh callback threads); atexit runs after, too late. Private but stable since 3.9 (it
    # serves concurrent.futures); without it, closing stays the caller's job as documented.
    global _EXIT_HOOK_REGISTERED
    if _EXIT_HOOK_REGISTERED:
        return
    register = getattr(threading, "_register_atexit", None)
    if register is None:
        return
    try:
        register(_close_open_links)
        _EXIT_HOOK_REGISTERED = True
    except RuntimeError:  # already shutting down
        pass


def _payload_of(sample) -> bytes | int:
    """A sample's payload, or only its size where it is too large to be worth copying out of Zenoh."""
    payload = sample.payload
    n = len(payload)
    return payload.to_bytes() if n <= MAX_PAYLOAD_BYTES else n


def _decoded(body: bytes) -> PeerState | PeerStateError:
    """The state a PEER_STATE_SIZE body encodes, or why it must be dropped."""
    try:
        return decode_peer_state(body)
    except PeerStateError as exc:
        return exc


class PeerLink:
    """One vehicle's peer states and liveliness on Zenoh: on a session of its own (``settings``)
    or on one it shares with the other agents of its process (``session``)."""

    def __init__(
        self,
        settings: ZenohSettings | None,
        swarm_id: str,
        vehicle_id: int,
        *,
        accept: Callable[[PeerState], bool] | None = None,
        inbox_size: int = DEFAULT_INBOX_SIZE,
        area_cell_m: float = 0.0,
        signer: PeerSigner | None = None,
        verifier: PeerVerifier | None = None,
        session=None,
        intake: "SharedIntake | None" = None,
    ) -> None:
        if (settings is None) == (session is None):
            raise TypeError("give either settings (a session of the link's own) or session (a shared one)")
        if intake is not None and (intake.session is not session or intake.swarm_id != swarm_id
                                   or intake.area_cells != bool(area_cell_m)):
            raise ValueError("the intake must be on the link's session, swarm and area cells")
        if settings is not None and not isinstance(settings, ZenohSettings):
            raise TypeError(f"settings must be ZenohSettings, got {type(settings).__name__}")
        if not valid_swarm_id(swarm_id):
            raise ValueError(f"swarm_id {swarm_id!r}: use letters, digits, '_', '.', '-'")
        if isinstance(vehicle_id, bool) or not isinstance(vehicle_id, int) or not 1 <= vehicle_id <= MAX_VEHICLE_ID:
            raise ValueError(f"vehicle_id {vehicle_id!r}: expected an integer in 1..{MAX_VEHICLE_ID}")
        if inbox_size < 1:
            raise ValueError(f"inbox_size must be >= 1, got {inbox_size}")
        if isinstance(area_cell_m, bool) or not isinstance(area_cell_m, (int, float)) \
                or not (area_cell_m == 0 or 0 < area_cell_m < math.inf):
            raise ValueError(f"area_cell_m {area_cell_m!r}: 0 (off) or a finite side in metres > 0")
        self.settings = settings
        self.swarm_id = swarm_id
        self.vehicle_id = vehicle_id
        if signer is not None and signer.vehicle_id != vehicle_id:
            raise ValueError(f"the key of vehicle {signer.vehicle_id} given to vehicle {vehicle_id}")
        self.accept = accept
        self.area_cell_m = float(area_cell_m)
        self._signer = signer
        self._verifier = verifier
        self._payload_size = PEER_STATE_SIZE if verifier is None else SIGNED_PEER_STATE_SIZE
        self._state_prefix = state_prefix(swarm_id)
        self._alive_prefix = alive_prefix(swarm_id)

        # Inbox: a RingChannel drained by the agent's own thread in poll(). A Python callback
        # would run on a Zenoh thread and contend for the GIL with the control loop on every
        # sample of every peer (measured: ~20 % of an agent's CPU in a 16-aircraft swarm); the
        # ring costs nothing until polled and, like "latest state" wants, drops the oldest when
        # full. Arrival is stamped when drained: the agent drains once per tick, and ages in
        # the neighbour table are taken on the swarm time base, not from this stamp.
        self._inbox_size = inbox_size
        self._last_seq: dict[int, int] = {}
        self._key_ids: dict[str, int | None] = {}  # received key -> its vehicle id (None: not an id)
        self._missed = 0  # sequence numbers never received (transport loss or a full ring)
        self._events: deque[tuple[str, int]] = deque(maxlen=inbox_size)
        self._alive: set[int] = set()
        self._alive_cond = threading.Condition()

        self._counts = {"published": 0, "received": 0, "delivered": 0, "joined": 0, "departed": 0, "echoed": 0}
        self._alive_bad_key = 0  # written only by the liveliness callback thread
        self._dropped = dict.fromkeys(DROP_REASONS, 0)

        self._shared = session  # a session of the process's, neither opened nor closed here
        # local agents are heard through the shared session; on a session of our own only
        # remote ones exist, and our own states never come back
        self._locality = zenoh.Locality.ANY if session is not None else zenoh.Locality.REMOTE
        self._sent: deque[bytes] = deque(maxlen=ECHO_MEMORY)
        self._session = None
        self._publisher = None
        self._state_subs: dict[tuple[int, int] | None, object] = {}  # cell (None: no cells) -> subscriber
        self._intake = intake  # receives for us where given: our subscriptions are its routes
        self._fed: deque[tuple[str, bytes | int, PeerState | PeerStateError | None]] = deque(maxlen=inbox_size)
        self._cell: tuple[int, int] | None = None  # the cell we publish in (area cells on)
        self._alive_sub = None
        self._token = None
        self._close_lock = threading.Lock()
        self._put_kind = zenoh.SampleKind.PUT

    # -- lifecycle ---------------------------------------------------------------------------

    def open(self) -> "PeerLink":
        if self._session is not None:
            return self
        session = self._shared if self._shared is not None else open_session(self.settings)
        try:
            # Subscriber before the token: a peer that sees our token can count on delivery.
            # With area cells both wait for our first position (publish()).
            if not self.area_cell_m:
                self._state_subs[None] = self._declare_subscriber(session, states_key_expr(self.swarm_id))
                self._publisher = self._declare_publisher(session, state_key(self.swarm_id, self.vehicle_id))
            liveliness = session.liveliness()
            self._alive_sub = liveliness.declare_subscriber(f"{self._alive_prefix}*", self._on_alive, history=True)
            self._token = liveliness.declare_token(alive_key(self.swarm_id, self.vehicle_id))
        except BaseException:
            self._session = session
            self.close()
            raise
        self._session = session
        with _OPEN_LINKS_LOCK:
            _OPEN_LINKS.add(self)
        _register_exit_hook()
        mode = "shared session" if self._shared is not None else self.settings.mode
        log.info("peer link open: vehicle %d on %s* (%s%s)", self.vehicle_id, self._state_prefix, mode,
                 f", area cells of {self.area_cell_m:g} m" if self.area_cell_m else "")
        return self

    def _declare_subscriber(self, session, key_expr: str):
        if self._intake is not None:
            return self._intake.route(self, key_expr)
        return session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(self._inbox_size),
                                          allowed_origin=self._locality)

    def _declare_publisher(self, session, key: str):
        # Express on a session of our own: the put is written at once. On a shared session the
        # put is handed to Zenoh's transmit task, which batches it with the others due, rather
        # than writing to every peer's socket in the one thread that runs all the process's
        # agents, which delayed their ticks (benchmarks/bench_swarm.py realtime, 50 aircraft, 25
        # agents a process: 3.4 % of deadlines missed with express puts, 0.6 % without; delivery
        # latency the same either way, p50 0.45-0.57 ms, p99 0.8-1.0 ms, benchmarks/bench_peers.py)
        return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP,
                                         express=self._shared is None, allowed_destination=self._locality)

    def _enter_cell(self, session, cell: tuple[int, int]) -> None:
        """Publish under ``cell`` and listen to the nine cells around it. New subscriptions come
        first, so no cell near us goes unheard during the change; the cells left behind are at
        least one side (more than the radio range) away from anywhere in ``cell``."""
        wanted = cells_around(cell)
        for c in wanted - self._state_subs.keys():
            self._state_subs[c] = self._declare_subscriber(session, states_key_expr(self.swarm_id, c))
        for c in [c for c in self._state_subs if c not in wanted]:
            self._undeclare(self._state_subs.pop(c))
        old, self._publisher = self._publisher, self._declare_publisher(
            session, area_state_key(self.swarm_id, cell, self.vehicle_id))
        if old is not None:
            self._undeclare(old)
        self._cell = cell

    @staticmethod
    def _undeclare(entity) -> None:
        try:
            entity.undeclare()
        except Exception as exc:  # already gone with a failed session: nothing to undo
            log.debug("undeclare failed: %s", exc)

    def close(self) -> None:
        """Undeclare everything and close the session (not a shared one); idempotent, never raises."""
        with self._close_lock:
            session, self._session = self._session, None
            if session is None:
                return
            entities = (self._token, self._alive_sub, *self._state_subs.values(), self._publisher)
            self._token = self._alive_sub = self._publisher = self._cell = None
            self._state_subs = {}
            for entity in entities:
                if entity is not None:
                    self._undeclare(entity)
            try:
                if self._shared is None:
                    session.close()  # not ``with``: 'Already borrowed' (docs/zenoh.md, Sessions)
            except Exception as exc:
                log.warning("closing the Zenoh session failed: %s", exc)
            with _OPEN_LINKS_LOCK:
                _OPEN_LINKS.discard(self)
        with self._alive_cond:
            self._alive.clear()
            self._alive_cond.notify_all()

    def __enter__(self) -> "PeerLink":
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- Zenoh callback (Zenoh's thread: short, no Zenoh calls) -------------------------------

    def _on_alive(self, sample) -> None:
        key = str(sample.key_expr)
        vid = vehicle_id_of_key(key) if key.startswith(self._alive_prefix) else None
        if vid is None:
            self._alive_bad_key += 1
            return
        if vid == self.vehicle_id:
            return  # our own token
        joined = sample.kind == self._put_kind
        with self._alive_cond:
            if joined:
                self._alive.add(vid)
            else:
                self._alive.discard(vid)
            self._events.append(("joined" if joined else "departed", vid))
            self._alive_cond.notify_all()

    # -- agent side --------------------------------------------------------------------------

    def publish(self, state: PeerState) -> None:
        """Send our state (best effort: dropped rather than queued under congestion)."""
        if state.vehicle_id != self.vehicle_id:
            raise ValueError(f"state of vehicle {state.vehicle_id} published by vehicle {self.vehicle_id}")
        session = self._session
        if session is None:
            raise RuntimeError("PeerLink is not open")
        if self.area_cell_m:
            cell = area_cell(state.position_m, self.area_cell_m)
            if cell != self._cell:
                self._enter_cell(session, cell)
        payload = encode_peer_state(state)
        if self._signer is not None:
            payload = self._signer.sign(payload)
        if self._shared is not None:
            self._sent.append(payload)
        self._publisher.put(payload)
        self._counts["published"] += 1

    def poll(self, now_s: float | None = None) -> list[tuple[PeerState, float]]:
        """Drain the inbox: valid states from other vehicles, each with the monotonic time it was drained.

        With a verifier, ``now_s`` (the receiver's swarm time; None before it has one) is what
        a state's time must lie near. Exceptions raised by ``accept`` propagate (a bug in the
        caller's filter).
        """
        received: list[tuple[PeerState, bytes]] = []
        if self._intake is None:
            for sub in tuple(self._state_subs.values()):
                self._drain(sub, received)
        else:
            self._take_fed(received)
        if self._verifier is None:
            states = [state for state, _ in received]
        else:
            states = self._verifier.admit(received, now_s, self._drop)
        out: list[tuple[PeerState, float]] = []
        t = time.monotonic()
        for state in states:
            last = self._last_seq.get(state.vehicle_id)
            if last is not None and state.seq > last + 1:
                self._missed += state.seq - last - 1
            self._last_seq[state.vehicle_id] = state.seq
            if self.accept is not None and not self.accept(state):
                self._drop("radio")
                continue
            self._counts["delivered"] += 1
            out.append((state, t))
        return out

    def out_of_window(self) -> list[PeerState]:
        """The genuine states the last polls refused as out of window, a vehicle's newest
        (``PeerVerifier.out_of_window``); none without a verifier, which has no window."""
        return [] if self._verifier is None else self._verifier.out_of_window()

    def _drain(self, sub, received: list[tuple[PeerState, bytes]]) -> None:
        while (sample := sub.try_recv()) is not None:
            self._counts["received"] += 1
            data = _payload_of(sample)
            state = self._check(str(sample.key_expr), data)
            if state is not None:
                received.append((state, data))

    @property
    def intake(self) -> "SharedIntake | None":
        return self._intake

    def feed(self, key: str, data: bytes | int, decoded: PeerState | PeerStateError | None) -> None:
        """A sample the intake received for us: its key, its payload (its size where too large to
        copy) and the payload's first PEER_STATE_SIZE bytes decoded (None: not a state's size)."""
        self._fed.append((key, data, decoded))

    def _take_fed(self, received: list[tuple[PeerState, bytes]]) -> None:
        fed = self._fed
        while fed:
            key, data, decoded = fed.popleft()
            self._counts["received"] += 1
            state = self._check(key, data, decoded)
            if state is not None:
                received.append((state, data))

    def _check(self, key: str, data: bytes | int, decoded: PeerState | PeerStateError | None = None,
               ) -> PeerState | None:
        """The state ``data`` carries under ``key``, or None (dropped and counted, or our echo).
        ``decoded``: its first PEER_STATE_SIZE bytes already decoded (by the intake), else here."""
        if not key.startswith(self._state_prefix):
            return self._drop("swarm")
        # the id is the last chunk: state/<id>, or state/<cell>/<id> with area cells
        try:
            key_id = self._key_ids[key]
        except KeyError:  # a new key: parsed once (a few per peer), then looked up
            key_id = vehicle_id_of_key(key)
            if len(self._key_ids) < _MAX_CACHED_KEYS:
                self._key_ids[key] = key_id
        if key_id is None:
            return self._drop("key")
        if isinstance(data, int):
            return self._drop("size")
        if key_id == self.vehicle_id and data in self._sent:
            self._counts["echoed"] += 1
            return None
        if len(data) != self._payload_size:
            return self._drop("unsigned" if len(data) == PEER_STATE_SIZE else "size")
        if decoded is None:
            decoded = _decoded(data[:PEER_STATE_SIZE])  # the whole of an unsigned state, checked above
        if isinstance(decoded, PeerStateError):
            return self._drop(decoded.reason if decoded.reason in self._dropped else "size")
        state = decoded
        if key_id == self.vehicle_id or state.vehicle_id == self.vehicle_id:
            return self._drop("own_id")
        if state.vehicle_id != key_id:
            return self._drop("id_mismatch")
        return state

    def _drop(self, reason: str) -> None:
        if self._dropped[reason] == 0:
            log.warning("vehicle %d: dropping peer states: %s (counted in stats)", self.vehicle_id, reason)
        self._dropped[reason] += 1
        return None

    def events(self) -> list[tuple[str, int]]:
        """Drain liveliness events: ("joined" | "departed", vehicle_id), in arrival order."""
        out = []
        while True:
            try:
                kind, vid = self._events.popleft()
            except IndexError:
                break
            self._counts[kind] += 1
            out.append((kind, vid))
        return out

    def alive_peers(self) -> frozenset[int]:
        """Vehicle ids whose liveliness token is currently present (ours excluded)."""
        with self._alive_cond:
            return frozenset(self._alive)

    def wait_for_peers(self, ids: Iterable[int], timeout_s: float) -> bool:
        """Block until every vehicle in ``ids`` holds a liveliness token; False on timeout."""
        wanted = set(ids) - {self.vehicle_id}
        deadline = time.monotonic() + timeout_s
        with self._alive_cond:
            while not wanted <= self._alive:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or self._session is None:
                    return False
                self._alive_cond.wait(remaining)
            return True

    def stats(self) -> dict:
        """Counters: published, received (drained), delivered, joined/departed (drained
        events), echoed (our own states, handed back by a shared session), missed (sequence numbers never received), alive_bad_key, ``dropped`` by
        reason, whether states are authenticated and whether they come through a ``SharedIntake``,
        and with a verifier its roster counters."""
        out = dict(self._counts)
        out["missed"] = self._missed
        out["alive_bad_key"] = self._alive_bad_key
        out["dropped"] = dict(self._dropped)
        out["authenticated"] = self._verifier is not None
        out["shared_intake"] = self._intake is not None
        if self._verifier is not None:
            out.update(self._verifier.stats())
        return out


class SharedIntake:
    """The peer states of one process's links received once (simulation only): one subscription
    on the process's session, to every state key of the swarm, drained once per wake-up
    (``drain``). Each sample goes to the inbox of each link that has a route for its key: the
    subscriptions it would have declared (``states_key_expr``: every vehicle's key without area
    cells, its nine cells' keys with them). A payload of a state's size, signed or not, is
    decoded once for all of them. Open it before the links, so that none declares its token
    before the process can hear; close it after them."""

    def __init__(self, session, swarm_id: str, area_cells: bool, inbox_size: int = DEFAULT_INBOX_SIZE * 16):
        self.session, self.swarm_id, self.area_cells = session, swarm_id, area_cells
        self._inbox_size = inbox_size
        self._prefix = state_prefix(swarm_id)
        self._routes: dict[str, set[PeerLink]] = {}  # a key's routing chunk ("" or the cell "i_j") -> links
        self._sub = None
        self.drained = 0  # samples taken from Zenoh

    def open(self) -> "SharedIntake":
        if self._sub is None:
            expr = all_states_key_expr(self.swarm_id) if self.area_cells else states_key_expr(self.swarm_id)
            self._sub = self.session.declare_subscriber(expr, zenoh.handlers.RingChannel(self._inbox_size))
        return self

    def close(self) -> None:
        sub, self._sub = self._sub, None
        if sub is not None:
            PeerLink._undeclare(sub)

    def route(self, link: PeerLink, key_expr: str) -> "_Route":
        """``link``'s subscription to ``key_expr`` (``states_key_expr``), as a route here."""
        chunk = key_expr[len(self._prefix):].removesuffix("*").removesuffix("/")
        self._routes.setdefault(chunk, set()).add(link)
        return _Route(self, chunk, link)

    def _forget(self, chunk: str, link: PeerLink) -> None:
        links = self._routes.get(chunk)
        if links is not None:
            links.discard(link)
            if not links:
                del self._routes[chunk]

    def drain(self) -> None:
        """Every sample waiting, into the inboxes of the links it is routed to."""
        sub, prefix, routes = self._sub, self._prefix, self._routes
        if sub is None:
            return
        while (sample := sub.try_recv()) is not None:
            self.drained += 1
            key = str(sample.key_expr)
            rest = key[len(prefix):]
            chunk, _, last = rest.rpartition("/")  # state/<id>, or state/<cell>/<id> with area cells
            links = routes.get(chunk) if last and "/" not in chunk else None
            if not links:
                continue
            data = _payload_of(sample)
            decoded = None
            if not isinstance(data, int) and len(data) in (PEER_STATE_SIZE, SIGNED_PEER_STATE_SIZE):
                decoded = _decoded(data[:PEER_STATE_SIZE])
            for link in links:
                link.feed(key, data, decoded)


class _Route:
    """What ``SharedIntake.route`` hands a link in place of a subscriber: undeclared the same way."""

    def __init__(self, intake: SharedIntake, chunk: str, link: PeerLink):
        self._intake, self._chunk, self._link = intake, chunk, link

    def undeclare(self) -> None:
        self._intake._forget(self._chunk, self._link)


__all__ = ["PeerLink", "DROP_REASONS", "MAX_PAYLOAD_BYTES", "SharedIntake", "cells_around", "open_session"]
