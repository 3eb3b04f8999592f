"""The autopilots the conformance tests run against, each brought to GUIDED in the air once per
test module: ``arduplane``, the real ArduPlane 4.6.3 SITL firmware (sim_bridge.firmware.process),
and ``our_sitl``, our stand-in (sim_bridge.sitl) from its ground start with the firmware's
``plane.parm`` limits, both at speed-up 10 and both by the same bring-up (ground start, pre-arm,
TAKEOFF, arm, climb, GUIDED), whose record is the client's ``bring_up``.

A test is parametrised with ``@pytest.mark.parametrize("autopilot", [...], indirect=True)``.
"""

from __future__ import annotations

import os
import queue
import subprocess
import threading

import pytest
from pymavlink import mavutil

from sim_bridge.firmware.process import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    FirmwareOptions,
    FirmwareSitl,
    bring_up,
    free_instance,
)
from sim_bridge.sitl import launch
from tests.conformance.autopilot_client import AutopilotClient
from tests.conftest import ROOT
from tests.firmware import firmware_binary

SPEEDUP = 10.0
SYSID = 3
HOME = "51.5,-0.1,50"  # FirmwareOptions' default home
PLANE_PARM = ("--airspeed", "22", "--airspeed-min", "10", "--airspeed-max", "30", "--bank-limit-deg", "65",
              "--loiter-radius", "80")  # the firmware's plane.parm


def _arduplane(log_dir, up: bool = True):
    sitl = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(40), speedup=SPEEDUP, sysid=SYSID),
                        log_path=log_dir / "arduplane.log").start()
    try:
        conn = sitl.connect()
        record = bring_up(conn, sysid=SYSID, process=sitl) if up else None
    except BaseException:
        sitl.stop()
        raise
    client = AutopilotClient(conn, SYSID)
    client.bring_up = record
    client.companion_url = f"tcp:127.0.0.1:{sitl.options.companion_port}"  # SERIAL1
    return client, sitl.stop


def start_our_sitl(log_dir, args, source_system: int = GCS_SYSTEM, source_component: int = GCS_COMPONENT):
    """Our SITL (system SYSID, ``args`` added) and a connection to it: (connection, stop)."""
    log = open(log_dir / "our_sitl.log", "w")
    cmd = launch.command(["--speedup", f"{SPEEDUP:g}", "--sysid", str(SYSID), "--endpoint", launch.FREE_LOOPBACK_ENDPOINT,
                          *args])
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=log, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.strip()) for line in proc.stdout], daemon=True).start()

    def stop():
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()

    urls = launch.read_ready_lines(lines, proc, 1)
    if SYSID not in urls:
        stop()
        raise RuntimeError(f"our SITL did not start: {(log_dir / 'our_sitl.log').read_text()}")
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{urls[SYSID].rsplit(':', 1)[1]}", source_system=source_system,
                                      source_component=source_component, retries=20)
    return conn, stop


def _our_sitl(log_dir, up: bool = True):
    conn, stop = start_our_sitl(log_dir, ["--home", HOME, "--ground-start", *PLANE_PARM])
    try:
        record = bring_up(conn, sysid=SYSID) if up else None
    except BaseException:
        stop()
        raise
    client = AutopilotClient(conn, SYSID)
    client.bring_up = record
    client.companion_url = f"tcp:127.0.0.1:{conn.port.getpeername()[1]}"  # one endpoint for every client
    return client, stop


STARTERS = {"arduplane": _arduplane, "our_sitl": _our_sitl}


@pytest.fixture(scope="module")
def autopilot(request, tmp_path_factory):
    """An AutopilotClient of that autopilot, in GUIDED, armed, in the air."""
    client, stop = STARTERS[request.param](tmp_path_factory.mktemp(request.param))
    try:
        yield client
    finally:
        client.conn.close()
        stop()


@pytest.fixture(scope="module")
def booted(request, tmp_path_factory):
    """An AutopilotClient of that autopilot just after boot, on the ground (not brought up)."""
    client, stop = STARTERS[request.param](tmp_path_factory.mktemp(request.param + "-boot"), up=False)
    try:
        yield client
    finally:
        client.conn.close()
        stop()
