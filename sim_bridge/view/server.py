"""The viewer's web server: the page, its assets and a WebSocket of frames (tornado).

The server runs its own event loop on a thread of its own, so that the process it serves from
(a swarm run's launcher) goes on untouched. Every ``1 / rate_hz`` it takes one frame from its
source, encodes it once and offers it to every client; a client still busy with the previous
one is skipped for that frame (counted in ``stats()``), so a slow or vanished browser costs
nothing but its own frames. Clients may send replay controls (``ReplaySource.control``).
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
from dataclasses import dataclass
from pathlib import Path

import tornado.httpserver
import tornado.ioloop
import tornado.netutil
import tornado.web
import tornado.websocket

from sim_bridge.view.frames import DEFAULT_RATE_HZ, frame_json, scene_json
from sim_bridge.view.replay import ReplayError

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
MAX_MESSAGE_BYTES = 4096  # what a client may send: a control, not data


class ServerError(RuntimeError):
    """The server could not start: ``what`` names the address, ``reason`` why."""

    def __init__(self, what: str, reason: str):
        super().__init__(f"{what}: {reason}")
        self.what, self.reason = what, reason


@dataclass(frozen=True)
class ServerSettings:
    host: str = "127.0.0.1"
    port: int = 0  # 0: a free one
    rate_hz: float = DEFAULT_RATE_HZ

    def __post_init__(self):
        if not 0 <= self.port <= 65535:
            raise ServerError("port", f"0..65535, got {self.port}")
        if not 0 < self.rate_hz <= 100:
            raise ServerError("rate_hz", f"in (0, 100], got {self.rate_hz}")


def _retrieve(future) -> None:
    """A write to a client that went away fails; that is on_close's business, not the log's."""
    if not future.cancelled():
        future.exception()


class _Client(tornado.websocket.WebSocketHandler):
    def initialize(self, server: "ViewServer"):
        self.server = server
        self.pending = None  # the future of the last frame written, until it is flushed
        self.sent = self.dropped = 0

    def open(self):
        self.set_nodelay(True)
        self.server._clients.add(self)
        self.write_message(self.server._scene_text)
        self.server._send_status(self)
        if self.server._last_text is not None:
            self.offer(self.server._last_text)

    def offer(self, text: str) -> None:
        if self.pending is not None and not self.pending.done():
            self.dropped += 1
            return
        try:
            self.pending = self.write_message(text)
            self.sent += 1
        except tornado.websocket.WebSocketClosedError:
            self.server._forget(self)
            return
        self.pending.add_done_callback(_retrieve)

    def on_message(self, message):
        source = self.server.source
        try:
            command = json.loads(message)
            if not hasattr(source, "control"):
                raise ReplayError("command", "a live view takes no controls")
            source.control(command)
        except (ValueError, ReplayError) as exc:
            self.write_message(json.dumps({"type": "error", "error": str(exc)}))
            return
        self.server._tick()  # show the new position at once
        for client in list(self.server._clients):
            self.server._send_status(client)

    def on_close(self):
        self.server._forget(self)


class _Stats(tornado.web.RequestHandler):
    def initialize(self, server: "ViewServer"):
        self.server = server

    def get(self):
        self.set_header("Cache-Control", "no-store")
        self.write(self.server.stats())


class _Page(tornado.web.RequestHandler):
    def get(self):
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.write((STATIC_DIR / "index.html").read_bytes())


class ViewServer:
    """Serves ``source`` (a ``LiveSource`` or ``ReplaySource``) until ``stop``."""

    def __init__(self, source, settings: ServerSettings = ServerSettings()):
        self.source = source
        self.settings = settings
        self._scene_text = json.dumps(scene_json(source.scene))
        self._clients: set[_Client] = set()
        self._last_frame = self._last_text = None
        self._frames = 0
        self._sent_closed = self._dropped_closed = 0  # totals of clients gone
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._stats: dict = {}
        self.port: int | None = None

    @property
    def url(self) -> str:
        host = self.settings.host if ":" not in self.settings.host else f"[{self.settings.host}]"
        return f"http://{host}:{self.port}/"

    def start(self) -> "ViewServer":
        try:
            sockets = tornado.netutil.bind_sockets(self.settings.port, self.settings.host)
        except OSError as exc:
            raise ServerError(f"{self.settings.host}:{self.settings.port}", str(exc)) from None
        self.port = sockets[0].getsockname()[1]
        self._thread = threading.Thread(target=self._run, args=(sockets,), name="swarm-view", daemon=True)
        self._thread.start()
        self._started.wait()
        return self

    def _run(self, sockets) -> None:
        self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(self._loop)
        app = tornado.web.Application([
            (r"/", _Page),
            (r"/ws", _Client, {"server": self}),
            (r"/stats", _Stats, {"server": self}),
            (r"/static/(.*)", tornado.web.StaticFileHandler, {"path": str(STATIC_DIR)}),
        ], websocket_max_message_size=MAX_MESSAGE_BYTES)
        server = tornado.httpserver.HTTPServer(app)
        server.add_sockets(sockets)
        ticker = tornado.ioloop.PeriodicCallback(self._tick, 1000.0 / self.settings.rate_hz)
        ticker.start()
        self._started.set()
        try:
            self._loop.run_forever()
        finally:
            ticker.stop()
            server.stop()
            for client in list(self._clients):
                client.close()
            self._loop.run_until_complete(asyncio.sleep(0))
            self._loop.close()

    def _tick(self) -> None:
        try:
            frame = self.source.frame()
        except Exception:  # a bad frame must not end the page, nor the run it serves
            log.exception("viewer: no frame this time")
            return
        if frame is None or frame is self._last_frame:
            return
        self._last_frame, self._last_text = frame, json.dumps(frame_json(frame))
        self._frames += 1
        for client in list(self._clients):
            client.offer(self._last_text)
        self._stats = self._compute_stats()

    def _send_status(self, client: _Client) -> None:
        if hasattr(self.source, "state"):
            try:
                client.write_message(json.dumps(self.source.state().to_json()))
            except tornado.websocket.WebSocketClosedError:
                self._forget(client)

    def _forget(self, client: _Client) -> None:
        if client in self._clients:
            self._clients.discard(client)
            self._sent_closed += client.sent
            self._dropped_closed += client.dropped

    def _compute_stats(self) -> dict:
        clients = list(self._clients)
        return {"frames": self._frames, "clients": len(clients),
                "frames_sent": self._sent_closed + sum(c.sent for c in clients),
                "frames_dropped": self._dropped_closed + sum(c.dropped for c in clients)}

    def stats(self) -> dict:
        """Frames built, clients connected, frames sent and dropped (a client still busy)."""
        return dict(self._stats) if self._stats else self._compute_stats()

    def stop(self) -> None:
        if self._loop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10)
            self._loop = self._thread = None

    def __enter__(self) -> "ViewServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
