"""MAVLink byte transport for the SITL: sockets, framing, signing checks and receive counters.

Endpoints (pymavlink URL style):

* ``tcpin:HOST:PORT`` — TCP server, any number of clients (port 0 picks a free port);
* ``udpin:HOST:PORT`` — bind, reply to every peer that has sent something;
* ``udpout:HOST:PORT`` — send to a fixed address, accept replies.

Every peer gets its own framer: bytes that are not MAVLink, frames with bad CRCs, malformed
frames, rejected signatures, unknown message ids and frames left truncated are dropped and
counted in ``RxStats``; the framer re-synchronises on the next start byte.
"""

from __future__ import annotations

import logging
import os
import select
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass, fields

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

log = logging.getLogger("sitl.rx")

_STX_V1 = 0xFE
_STX_V2 = 0xFD
_SIGNATURE_LEN = 13
_STALE_PARTIAL_S = 0.5  # wall seconds an incomplete frame may wait for its remaining bytes
_MAX_LOGGED_PER_KIND = 20


@dataclass
class RxStats:
    """Receive counters (dropped input by kind, plus accepted frames)."""

    frames_ok: int = 0
    garbage_bytes: int = 0
    bad_crc: int = 0
    bad_signature: int = 0
    malformed: int = 0
    truncated: int = 0
    unknown_msg: int = 0
    other_target: int = 0  # addressed to another system or component: not acted on, passed on
    bad_command: int = 0
    unsupported_command: int = 0
    bad_setpoint: int = 0
    bad_param: int = 0

    def total_dropped(self) -> int:
        return sum(getattr(self, f.name) for f in fields(self) if f.name != "frames_ok")

    def summary(self) -> str:
        return " ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))


class StatsLog:
    """Counts an event and logs it (the first few of each kind, then every 100th)."""

    def __init__(self, stats: RxStats, name: str) -> None:
        self.stats = stats
        self.name = name

    def count(self, kind: str, detail: str, n: int = 1) -> None:
        value = getattr(self.stats, kind) + n
        setattr(self.stats, kind, value)
        if value <= _MAX_LOGGED_PER_KIND or value % 100 == 0:
            log.warning("%s: dropped %s (%s), %s=%d", self.name, kind, detail, kind, value)


def _frame_length(buf: bytearray) -> int | None:
    """Full length of the frame starting at buf[0], None if the header is incomplete."""
    if buf[0] == _STX_V1:
        return None if len(buf) < 2 else 6 + buf[1] + 2
    if len(buf) < 3:
        return None
    signed = buf[2] & mavlink.MAVLINK_IFLAG_SIGNED
    return 10 + buf[1] + 2 + (_SIGNATURE_LEN if signed else 0)


class Framer:
    """Splits a byte stream into decoded MAVLink messages, counting what it drops."""

    def __init__(self, decoder: mavlink.MAVLink, counter: StatsLog) -> None:
        self.decoder = decoder
        self.counter = counter
        self.buf = bytearray()
        self.last_rx_wall = time.monotonic()

    def feed(self, data: bytes) -> list:
        if data:
            self.buf.extend(data)
            self.last_rx_wall = time.monotonic()
        out = []
        buf = self.buf
        while buf:
            if buf[0] not in (_STX_V1, _STX_V2):
                start = next((i for i, b in enumerate(buf) if b in (_STX_V1, _STX_V2)), len(buf))
                self.counter.count("garbage_bytes", f"{start} bytes without a start marker", start)
                del buf[:start]
                continue
            if buf[0] == _STX_V2 and len(buf) >= 3 and buf[2] & ~mavlink.MAVLINK_IFLAG_SIGNED:
                self.counter.count("malformed", f"incompat_flags 0x{buf[2]:02x}")
                del buf[:1]
                continue
            length = _frame_length(buf)
            if length is None or len(buf) < length:
                break
            frame = bytearray(buf[:length])
            try:
                msg = self.decoder.decode(frame)
            except mavlink.MAVError as err:
                reason = str(err.message if hasattr(err, "message") else err)
                if "signature" in reason:
                    self.counter.count("bad_signature", "unsigned or badly signed frame")
                    del buf[:length]
                elif "CRC" in reason:
                    self.counter.count("bad_crc", reason)
                    del buf[:1]
                else:
                    self.counter.count("malformed", reason)
                    del buf[:1]
                continue
            except Exception as err:  # any decoder failure is bad input, never a crash
                self.counter.count("malformed", repr(err))
                del buf[:1]
                continue
            if isinstance(msg, mavlink.MAVLink_unknown):
                # its CRC cannot be checked: resynchronise inside it as after a bad CRC
                self.counter.count("unknown_msg", f"message id {msg.get_msgId()}")
                del buf[:1]
                continue
            del buf[:length]
            self.counter.stats.frames_ok += 1
            out.append(msg)
        return out

    def expire_partial(self) -> None:
        """Drop an incomplete frame that has waited too long for the rest of its bytes."""
        if self.buf and time.monotonic() - self.last_rx_wall > _STALE_PARTIAL_S:
            self.counter.count("truncated", f"{len(self.buf)} bytes of an incomplete frame")
            self.buf.clear()


@dataclass(frozen=True)
class SigningConfig:
    """MAVLink 2 signing: a 32-byte key; unsigned input is rejected except RADIO_STATUS."""

    key: bytes
    link_id: int = 0


SIGNING_TIMESTAMP_MAX = 2**48 - 1  # a signature carries 48 bits of it (pymavlink's struct packing raises beyond 64)


def signing_timestamp_now() -> int:
    # 10 microsecond units since 2015-01-01 (MAVLink signing convention), on wall time so that
    # clients' timestamps compare whatever the simulation speed-up
    return int((time.time() - 1420070400) * 100000)


def _allow_unsigned(_mav, msg_id: int) -> bool:
    return msg_id == mavlink.MAVLINK_MSG_ID_RADIO_STATUS


def make_decoder(signing: SigningConfig | None) -> mavlink.MAVLink:
    dec = mavlink.MAVLink(None, 0, 0)
    if signing is not None:
        dec.signing.secret_key = signing.key
        dec.signing.timestamp = signing_timestamp_now()
        dec.signing.allow_unsigned_callback = _allow_unsigned
    return dec


class Peer:
    """One remote end: a TCP connection or a UDP address, with its own framer."""

    def __init__(self, name: str, framer: Framer, sock: socket.socket | None, addr=None) -> None:
        self.name = name
        self.framer = framer
        self.sock = sock
        self.addr = addr

    def __repr__(self) -> str:
        return f"Peer({self.name})"


class Endpoint:
    """A MAVLink endpoint: ``poll`` returns received messages, ``send`` writes to all peers."""

    def __init__(self, url: str, counter: StatsLog, signing: SigningConfig | None = None) -> None:
        self.url = url
        self.counter = counter
        self.signing = signing
        kind, host, port = _parse_url(url)
        self.kind = kind
        self.peers: dict[object, Peer] = {}
        self.listen: socket.socket | None = None
        self.udp: socket.socket | None = None
        if kind == "tcpin":
            self.listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.listen.bind((host, port))
            self.listen.listen(8)
            self.listen.setblocking(False)
            self.local_port = self.listen.getsockname()[1]
        else:
            self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.udp.setblocking(False)
            if kind == "udpin":
                self.udp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.udp.bind((host, port))
                self.local_port = self.udp.getsockname()[1]
            else:
                self.udp.bind(("0.0.0.0", 0))
                self.local_port = self.udp.getsockname()[1]
                self._add_udp_peer((host, port))
        self.bound_url = f"{kind}:{host}:{self.local_port if kind != 'udpout' else port}"
        self._held: list[bytes] | None = None  # messages held by ``coalesced``

    def _new_framer(self) -> Framer:
        return Framer(make_decoder(self.signing), self.counter)

    def set_signing(self, signing: SigningConfig | None, initial_timestamp: int = 0) -> None:
        """Require (or, None, stop requiring) signed input from every peer, present and future."""
        self.signing = signing
        for peer in self.peers.values():
            s = peer.framer.decoder.signing
            s.secret_key = signing.key if signing is not None else None
            s.timestamp = max(initial_timestamp, signing_timestamp_now()) if signing is not None else 0
            s.allow_unsigned_callback = _allow_unsigned if signing is not None else None

    def _add_udp_peer(self, addr) -> Peer:
        peer = Peer(f"udp {addr[0]}:{addr[1]}", self._new_framer(), None, addr)
        self.peers[addr] = peer
        return peer

    def fileno_list(self) -> list[socket.socket]:
        socks = [p.sock for p in self.peers.values() if p.sock is not None]
        socks.append(self.listen if self.listen is not None else self.udp)
        return socks

    def handle_readable(self, sock: socket.socket) -> list[tuple[Peer, object]]:
        """Read what ``sock`` has; returns (peer, message) pairs."""
        out: list[tuple[Peer, object]] = []
        if sock is self.listen:
            try:
                conn, addr = self.listen.accept()
            except OSError:
                return out
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            peer = Peer(f"tcp {addr[0]}:{addr[1]}", self._new_framer(), conn, addr)
            self.peers[conn] = peer
            log.info("%s: client connected: %s", self.url, peer.name)
            return out
        if sock is self.udp:
            for _ in range(64):
                try:
                    data, addr = self.udp.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable reported on a later call
                    break
                peer = self.peers.get(addr) or self._add_udp_peer(addr)
                out.extend((peer, m) for m in peer.framer.feed(data))
            return out
        peer = self.peers.get(sock)
        if peer is None:
            return out
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return out
        except OSError:
            data = b""
        if not data:
            self._drop_peer(peer)
            return out
        out.extend((peer, m) for m in peer.framer.feed(data))
        return out

    def _drop_peer(self, peer: Peer) -> None:
        if peer.framer.buf:
            self.counter.count("truncated", f"{len(peer.framer.buf)} bytes left at disconnect")
            peer.framer.buf.clear()
        log.info("%s: client disconnected: %s", self.url, peer.name)
        self.peers.pop(peer.sock, None)
        try:
            peer.sock.close()
        except OSError:
            pass

    def housekeeping(self) -> None:
        for peer in list(self.peers.values()):
            peer.framer.expire_partial()

    @contextmanager
    def coalesced(self):
        """Messages sent to every peer inside the block leave in one write (one wakeup of the
        reader for a physics step's telemetry, instead of one per message)."""
        if self._held is not None:  # nested: the outer block sends
            yield
            return
        self._held = []
        try:
            yield
        finally:
            held, self._held = self._held, None
            if held:
                self.send(held[0] if len(held) == 1 else b"".join(held))

    def forward(self, data: bytes, source: Peer) -> None:
        """Pass a frame on to every peer but the one it came from (ArduPilot's routing between
        its links: a ground station reaches the companion computer through the autopilot)."""
        for peer in [p for p in self.peers.values() if p is not source]:
            self.send(data, only=peer)

    def send(self, data: bytes, only: Peer | None = None) -> None:
        if only is None and self._held is not None:
            self._held.append(data)
            return
        targets = [only] if only is not None else list(self.peers.values())
        for peer in targets:
            try:
                if peer.sock is not None:
                    peer.sock.send(data)
                else:
                    self.udp.sendto(data, peer.addr)
            except (BlockingIOError, InterruptedError):
                pass  # a slow reader loses telemetry rather than stalling the simulation
            except OSError:
                if peer.sock is not None:
                    self._drop_peer(peer)

    def close(self) -> None:
        for peer in list(self.peers.values()):
            if peer.sock is not None:
                peer.sock.close()
        self.peers.clear()
        for s in (self.listen, self.udp):
            if s is not None:
                s.close()


def _parse_url(url: str) -> tuple[str, str, int]:
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("tcpin", "udpin", "udpout"):
        raise ValueError(f"endpoint must be tcpin:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT, got {url!r}")
    return parts[0], parts[1], int(parts[2])


def poll(endpoints: list[Endpoint], timeout_s: float) -> list[tuple[Endpoint, Peer, object]]:
    """Wait up to ``timeout_s`` for input on any endpoint; returns (endpoint, peer, message)."""
    owner: dict[socket.socket, Endpoint] = {}
    for ep in endpoints:
        for s in ep.fileno_list():
            owner[s] = ep
    try:
        readable, _, _ = select.select(list(owner), [], [], max(0.0, timeout_s))
    except (OSError, ValueError):
        return []
    out = []
    for s in readable:
        ep = owner[s]
        out.extend((ep, peer, msg) for peer, msg in ep.handle_readable(s))
    return out
