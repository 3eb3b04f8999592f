"""A rogue Zenoh session attached to a running swarm's router: it records the genuine states it
sees and sends forged, tampered, replayed and out-of-window ones, or floods, from a thread."""

from __future__ import annotations

import os
import struct
import threading
import time
from collections import Counter, deque

import zenoh

from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import PEER_STATE_SIZE, all_states_key_expr, decode_peer_state, encode_peer_state, state_key

AUX_OFFSET = 32  # z^alpha east, north: two float32 (docs/zenoh.md)


class Rogue:
    def __init__(self, router_endpoint: str, swarm_id: str, extra_json5: dict | None = None):
        self.swarm_id = swarm_id
        settings = ZenohSettings(mode="client", connect=(router_endpoint,), extra_json5=extra_json5 or {})
        self.session = zenoh.open(build_zenoh_config(settings))
        self._lock = threading.Lock()
        self.captured: dict[int, deque[tuple[float, bytes]]] = {}
        self.sent: Counter[str] = Counter()  # by kind
        self.sent_to: Counter[int] = Counter()  # by the vehicle id it is sent under
        self._sub = self.session.declare_subscriber(all_states_key_expr(swarm_id), self._on_state)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _on_state(self, sample) -> None:
        data = sample.payload.to_bytes()
        try:
            vid = decode_peer_state(data[:PEER_STATE_SIZE]).vehicle_id
        except ValueError:
            return
        with self._lock:
            self.captured.setdefault(vid, deque(maxlen=400)).append((time.monotonic(), data))

    def genuine(self, vid: int, age_s: float = 0.0) -> bytes | None:
        """The newest genuine state of ``vid`` at least ``age_s`` old."""
        now = time.monotonic()
        with self._lock:
            for t, data in reversed(self.captured.get(vid, ())):
                if now - t >= age_s:
                    return data
        return None

    # --- what it sends ---------------------------------------------------------------------

    def forged(self, vid: int, aux_m: tuple[float, float], time_shift_s: float = 0.01) -> bytes | None:
        """A state of ``vid`` that guesses its window (its newest time and seq, moved on a little),
        its auxiliary put at ``aux_m``, with a signature of random bytes."""
        data = self.genuine(vid)
        if data is None:
            return None
        s = decode_peer_state(data[:PEER_STATE_SIZE])
        body = encode_peer_state(type(s)(s.vehicle_id, s.seq + 1, s.time_s + time_shift_s, s.position_m, aux_m,
                                         s.heading_rad, s.speed_m_s, s.status, s.loiter_point_m, s.ghost_radius_m))
        return body + os.urandom(64)

    def tampered(self, vid: int, aux_m: tuple[float, float]) -> bytes | None:
        """The newest genuine state of ``vid`` with its auxiliary moved, its signature kept."""
        data = self.genuine(vid)
        if data is None:
            return None
        return data[:AUX_OFFSET] + struct.pack("<2f", *aux_m) + data[AUX_OFFSET + 8:]

    def put(self, vid: int, payload: bytes | None, kind: str) -> None:
        if payload is not None:
            self.session.put(state_key(self.swarm_id, vid), payload)
            self.sent[kind] += 1
            self.sent_to[vid] += 1

    def start(self, attack, rate_hz: float) -> None:
        """Call ``attack(self, i)`` about ``rate_hz`` times a second from a thread, until ``stop``."""
        def loop():
            period, i, t0 = 1.0 / rate_hz, 0, time.monotonic()
            while not self._stop.is_set():
                attack(self, i)
                i += 1
                ahead = t0 + i * period - time.monotonic()
                if ahead > 0.001:
                    time.sleep(ahead)

        self._thread = threading.Thread(target=loop, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)

    def close(self) -> None:
        self.stop()
        self._sub.undeclare()
        self.session.close()
