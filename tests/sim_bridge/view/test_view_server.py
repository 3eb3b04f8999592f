"""The viewer's server on a real socket: its page, assets, frames and replay controls."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import time
import urllib.request

import numpy as np
import pytest
from tornado.websocket import websocket_connect

from sim_bridge.output.recording import RunRecorder
from sim_bridge.view.replay import ReplaySource
from sim_bridge.view.server import ServerSettings, ViewServer
from tests.sim_bridge.records import PARAMS, head_on

WAIT_S = 60.0  # a bound on waiting for what must come, never a measure of speed


def crowd(n: int = 200, samples: int = 400):
    """``n`` aircraft on parallel lines moving east at 1 m/s, a sample a second."""
    rec = RunRecorder(scenario="crowd", mode="batch", step_s=0.1, params=PARAMS, ids=np.arange(1, n + 1), r_b_m=2.0,
                      turn_rate_limit_rad_s=1.0, n_samples=samples)
    y = 50.0 * np.arange(n)
    for t in range(samples):
        pos = np.stack([np.full(n, float(t)), y], axis=1)
        rec.append(float(t), pos, np.zeros(n), pos + 1.0, pos + 2.0, np.zeros(n))
    return rec.finish(wall_time_s=1.0)


@pytest.fixture
def replay_server():
    with ViewServer(ReplaySource(head_on()), ServerSettings(rate_hz=20)) as server:
        yield server


def fetch(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=WAIT_S) as response:
        return response.status, response.headers["Content-Type"], response.read()


async def next_message(conn, kind: str) -> dict:
    while True:
        message = json.loads(await asyncio.wait_for(conn.read_message(), WAIT_S))
        if message["type"] == kind:
            return message


def run(coroutine):
    return asyncio.run(coroutine)


def test_the_page_is_served_with_its_canvas_and_script(replay_server):
    status, kind, body = fetch(replay_server.url)
    assert status == 200 and kind.startswith("text/html")
    assert b'<canvas id="plane"' in body and b'src="/static/view.js"' in body


@pytest.mark.parametrize("asset", ["view.js", "view.css"])
def test_every_asset_the_page_names_is_served_from_the_package(replay_server, asset):
    status, _, body = fetch(replay_server.url + "static/" + asset)
    assert status == 200 and len(body) > 100


def test_the_page_loads_nothing_from_elsewhere(replay_server):
    for path in ("", "static/view.js", "static/view.css"):
        text = fetch(replay_server.url + path)[2].decode()
        assert "http://" not in text and "https://" not in text, path


def test_the_url_is_on_loopback_with_the_port_picked():
    with ViewServer(ReplaySource(head_on())) as server:
        assert server.url == f"http://127.0.0.1:{server.port}/" and server.port > 0


def test_a_client_gets_the_scene_first_then_frames(replay_server):
    async def go():
        conn = await websocket_connect(replay_server.url.replace("http", "ws") + "ws")
        first = json.loads(await conn.read_message())
        frame = await next_message(conn, "frame")
        conn.close()
        return first, frame
    first, frame = run(go())
    assert first["type"] == "scene" and first["ids"] == [7, 9] and first["r_alpha_m"] == 19.14
    assert frame["t_s"] == 0.0 and [a["id"] for a in frame["aircraft"]] == [7, 9]


def test_play_advances_the_frames_and_pause_holds_them(replay_server):
    async def go():
        conn = await websocket_connect(replay_server.url.replace("http", "ws") + "ws")
        await next_message(conn, "frame")
        conn.write_message(json.dumps({"command": "rate", "rate": 20}))
        conn.write_message(json.dumps({"command": "play"}))
        while (await next_message(conn, "frame"))["t_s"] < 5.0:
            pass
        conn.write_message(json.dumps({"command": "pause"}))
        paused = await next_message(conn, "replay")
        while paused["playing"]:
            paused = await next_message(conn, "replay")
        conn.close()
        return paused
    paused = run(go())
    assert not paused["playing"] and paused["t_s"] >= 5.0 and paused["rate"] == 20


def test_seek_shows_the_sample_at_that_time(replay_server):
    async def go():
        conn = await websocket_connect(replay_server.url.replace("http", "ws") + "ws")
        await next_message(conn, "frame")
        conn.write_message(json.dumps({"command": "seek", "t_s": 30.2}))
        frame = await next_message(conn, "frame")
        conn.close()
        return frame
    frame = run(go())
    assert frame["t_s"] == 30.0 and frame["aircraft"][0]["x_m"] == -20.0


def test_a_bad_command_is_answered_with_an_error_naming_it(replay_server):
    async def go():
        conn = await websocket_connect(replay_server.url.replace("http", "ws") + "ws")
        conn.write_message(json.dumps({"command": "rewind"}))
        error = await next_message(conn, "error")
        conn.close()
        return error
    assert "rewind" in run(go())["error"]


def _silent_client(port: int) -> socket.socket:
    """A WebSocket client that completes the handshake and then never reads."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    return sock


@pytest.mark.slow
def test_a_client_that_never_reads_loses_frames_and_blocks_no_one():
    source = ReplaySource(crowd(), rate=10.0)
    source.control({"command": "play"})
    with ViewServer(source, ServerSettings(rate_hz=50)) as server:
        silent = _silent_client(server.port)

        async def go():
            conn = await websocket_connect(server.url.replace("http", "ws") + "ws", max_message_size=1 << 24)
            seen, deadline = [], time.monotonic() + WAIT_S
            while server.stats()["frames_dropped"] == 0 and time.monotonic() < deadline:
                seen.append((await next_message(conn, "frame"))["t_s"])
            conn.close()
            return seen
        seen = run(go())
        silent.close()
        assert server.stats()["frames_dropped"] > 0
        assert len(seen) > 2 and seen == sorted(seen) and seen[-1] > seen[0]


def test_a_client_that_goes_away_is_forgotten_and_frames_go_on():
    source = ReplaySource(head_on(), rate=10.0)
    source.control({"command": "play"})
    with ViewServer(source, ServerSettings(rate_hz=20)) as server:
        async def go():
            url = server.url.replace("http", "ws") + "ws"
            gone = await websocket_connect(url)
            await next_message(gone, "frame")
            gone.close()
            conn = await websocket_connect(url)
            first = (await next_message(conn, "frame"))["t_s"]
            while (await next_message(conn, "frame"))["t_s"] <= first:
                pass
            while server.stats()["clients"] != 1:
                await asyncio.sleep(0.05)
            conn.close()
        run(go())
        assert server.stats()["frames"] > 1
