"""The autopilots the conformance tests run against, each brought to GUIDED in the air once per
test module: ``arduplane``, the real ArduPlane 4.6.3 SITL firmware (sim_bridge.arduplane_firmware),
and ``our_sitl``, our stand-in (sim_bridge.sitl), both at speed-up 10.

A test is parametrised with ``@pytest.mark.parametrize("autopilot", [...], indirect=True)``.
"""

from __future__ import annotations

import os
import queue
import subprocess
import threading

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.arduplane_firmware import (
    GCS_COMPONENT,
    GCS_SYSTEM,
    FirmwareOptions,
    FirmwareSitl,
    bring_up,
    free_instance,
)
from sim_bridge.sitl import launch
from tests.conftest import ROOT
from tests.conformance.autopilot_client import AutopilotClient
from tests.firmware import firmware_binary

SPEEDUP = 10.0
SYSID = 3


def _arduplane(log_dir):
    sitl = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(40), speedup=SPEEDUP, sysid=SYSID),
                        log_path=log_dir / "arduplane.log").start()
    try:
        conn = sitl.connect()
        bring_up(conn, sysid=SYSID, process=sitl)
    except BaseException:
        sitl.stop()
        raise
    return AutopilotClient(conn, SYSID), sitl.stop


def _our_sitl(log_dir):
    log = open(log_dir / "our_sitl.log", "w")
    cmd = launch.command(["--speedup", f"{SPEEDUP:g}", "--sysid", str(SYSID), "--endpoint", launch.FREE_LOOPBACK_ENDPOINT])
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
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{urls[SYSID].rsplit(':', 1)[1]}", source_system=GCS_SYSTEM,
                                      source_component=GCS_COMPONENT, retries=20)
    client = AutopilotClient(conn, SYSID)
    client.heartbeat()
    assert client.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    client.enter(mavlink.PLANE_MODE_GUIDED)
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
