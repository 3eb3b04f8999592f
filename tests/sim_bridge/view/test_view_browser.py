"""The viewer's page in headless Chromium: the aircraft drawn where the recorded truth puts
them, and moving, in a replayed batch run and in a live multi-process swarm run.

Each screenshot is taken with the drawing held (``swarmView.hold``), so the picture, the frame
time and the world-to-pixel transform the page reports belong together. Truth comes from the
run's own ``timeseries.csv``, never from the page.
"""

from __future__ import annotations

import json
import math
import queue
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from tornado.websocket import websocket_connect

from sim_bridge.batch.simulate import simulate
from sim_bridge.output.run_files import load_run, write_run_output
from swarm_agent.config.scenario import load_scenario
from swarm_agent.exit_codes import EXIT_INTERRUPTED
from tests.conftest import CONFIG, ROOT, SMALL_SWARM_LEAD_S, sigint_as_from_a_terminal
from tests.sim_bridge.view.browser import colour_near, held_screenshot, page_at, project, require_chromium, wait_for_frame

URL_TIMEOUT_S = 240.0  # wall seconds a command may take to print its URL: a bound, not a measure
MOVED_PX = 20  # the second picture's aircraft this far from the first's, at least


def _lines(stream) -> "queue.Queue[str]":
    lines: queue.Queue[str] = queue.Queue()

    def pump():
        for line in stream:
            lines.put(line)
        lines.put("")
    threading.Thread(target=pump, daemon=True).start()
    return lines


def _url(lines: "queue.Queue[str]", proc: subprocess.Popen) -> str:
    deadline = time.monotonic() + URL_TIMEOUT_S
    seen = []
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            continue
        seen.append(line)
        found = re.search(r"swarm view: (http://\S+)", line)
        if found:
            return found.group(1)
        if line == "" and proc.poll() is not None:
            break
    raise AssertionError("no 'swarm view: URL' line; output:\n" + "".join(seen)[-3000:])


def _truth_at(record, t_s: float) -> dict[int, tuple[float, float]]:
    out = {}
    for n, vid in enumerate(record.ids):
        x = np.interp(t_s, record.t_s, record.position_m[:, n, 0])
        y = np.interp(t_s, record.t_s, record.position_m[:, n, 1])
        out[int(vid)] = (float(x), float(y))
    return out


def _check_drawn_at_truth(record, drawn: dict, transform: dict, pixels: np.ndarray) -> dict[int, tuple[int, int]]:
    """Every aircraft drawn has its colour at the pixel of its recorded truth at its sample time."""
    where = {}
    for a in drawn["aircraft"]:
        x, y = _truth_at(record, a["sample_t_s"])[a["id"]]
        column, row = project(transform, x, y)
        assert colour_near(pixels, column, row, a["colour"]), (a, (x, y), (column, row))
        where[a["id"]] = (column, row)
    return where


def test_the_browser_is_there():
    assert require_chromium().is_file()


@pytest.mark.slow
def test_a_replayed_run_shows_its_aircraft_where_the_record_puts_them_and_moving(tmp_path):
    scenario = load_scenario(CONFIG / "crossing4.toml")
    out = tmp_path / "crossing4"
    write_run_output(simulate(scenario).record, out, plots=False)
    record, _ = load_run(out)
    proc = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "view", str(out), "--port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = _url(_lines(proc.stdout), proc)
        with page_at(url) as page:
            wait_for_frame(page)
            page.evaluate("window.swarmView.send({command: 'seek', t_s: 240}); "
                          "window.swarmView.send({command: 'rate', rate: 20}); window.swarmView.send({command: 'play'})")
            wait_for_frame(page, after_t_s=250.0)
            first, transform, pixels = held_screenshot(page, tmp_path / "replay_1.png")
            before = _check_drawn_at_truth(record, first, transform, pixels)
            wait_for_frame(page, after_t_s=first["t_s"] + 150.0)
            second, transform, pixels = held_screenshot(page, tmp_path / "replay_2.png")
            page.screenshot(path=str(tmp_path / "replay_page.png"))
            after = _check_drawn_at_truth(record, second, transform, pixels)
    finally:
        proc.terminate()
        proc.wait(30)
    assert len(first["aircraft"]) == len(scenario.vehicles)
    assert all(math.dist(before[i], after[i]) >= MOVED_PX for i in before)


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """``swarm-sim run --view`` of two SITL aircraft head-on at 4x, stopped (Ctrl-C) by the last test."""
    out = tmp_path_factory.mktemp("live") / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(out),
         "--speedup", "4", "--duration", "400", "--no-progress", "--no-plots", "--view", "--view-port", "0",
         "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=sigint_as_from_a_terminal)  # else the last test's Ctrl-C may go unheard for 400 s
    lines = _lines(proc.stdout)
    try:
        yield out, _url(lines, proc), proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(120)


@pytest.mark.slow
def test_a_viewer_attached_to_a_running_swarm_gets_its_aircraft_with_verified_states(live_run):
    out, _, run = live_run
    view = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "view", "--live", str(out), "--port", "0"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = _url(_lines(view.stdout), view)

        async def first_full_frame():
            import asyncio

            conn = await websocket_connect(url.replace("http", "ws") + "ws")
            while True:
                message = json.loads(await asyncio.wait_for(conn.read_message(), URL_TIMEOUT_S))
                if message["type"] == "frame" and len(message["aircraft"]) == 2 and all(
                        a["aux_x_m"] is not None and not a["ghost"] for a in message["aircraft"]):
                    conn.close()
                    return message
        import asyncio

        frame = asyncio.run(first_full_frame())
    finally:
        view.terminate()
        view.wait(30)
    assert run.poll() is None, "the run ended before the viewer attached"
    assert [a["id"] for a in frame["aircraft"]] == [1, 2] and frame["t_s"] > 0


@pytest.mark.slow
def test_a_live_run_shows_its_aircraft_where_their_truth_puts_them_and_moving(live_run, tmp_path):
    out, url, run = live_run
    with page_at(url) as page:
        wait_for_frame(page, after_t_s=5.0)
        first, transform1, pixels1 = held_screenshot(page, tmp_path / "live_1.png")
        wait_for_frame(page, after_t_s=first["t_s"] + 40.0)
        second, transform2, pixels2 = held_screenshot(page, tmp_path / "live_2.png")
        page.screenshot(path=str(tmp_path / "live_page.png"))
    run.send_signal(signal.SIGINT)  # the output holds what was recorded so far
    run.wait(180)
    assert run.returncode == EXIT_INTERRUPTED
    record, _ = load_run(out)
    before = _check_drawn_at_truth(record, first, transform1, pixels1)
    after = _check_drawn_at_truth(record, second, transform2, pixels2)
    assert len(first["aircraft"]) == 2
    assert all(math.dist(before[i], after[i]) >= MOVED_PX for i in before)
