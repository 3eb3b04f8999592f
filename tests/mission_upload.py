"""A mission file loaded into an autopilot by MAVProxy's ``wp load``, as an operator would: the
real ArduPlane 4.6.3 SITL (MAVProxy on SERIAL0, the agent's link on SERIAL1) or ours (one
endpoint for both)."""

from __future__ import annotations

import contextlib
from pathlib import Path

from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, Home, free_instance
from sim_bridge.sitl.launch import command
from swarm_agent.core.frames import GeoOrigin
from tests.firmware import ARDUPLANE, firmware_binary
from tests.mavproxy import MavProxy
from tests.sim_bridge.sitl.sitl_harness import SitlProcess

AUTOPILOTS = [ARDUPLANE, "our_sitl"]


@contextlib.contextmanager
def loaded(autopilot: str, mission: Path, home: GeoOrigin, tmp_path: Path, our_sitl_args=("--speedup", "5", "--sysid", "1")):
    """``mission`` in that autopilot (system 1, at ``home``), MAVProxy gone: the agent's link URL."""
    firmware = ours = None
    if autopilot == "arduplane":
        firmware = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(50), speedup=5,
                                                home=Home(home.lat_deg, home.lon_deg, home.alt_m)),
                                log_path=tmp_path / "arduplane.log").start()
        port, agent_url = firmware.options.port, f"tcp:127.0.0.1:{firmware.options.companion_port}"
    else:
        ours = SitlProcess(command(list(our_sitl_args)), tmp_path / "sitl.log")
        port = ours.port()
        agent_url = f"tcp:127.0.0.1:{port}"
    try:
        mp = MavProxy(port, tmp_path)
        try:
            mp.expect(r"Detected vehicle 1:1")
            mp.expect(r"Received \d+ parameters")  # the firmware is set up by then, its mission storage too
            mp.send(f"wp load {mission}")
            mp.expect(r"Sent all \d+ waypoints")
        finally:
            mp.stop()
        yield agent_url
    finally:
        for process in (firmware, ours):
            if process is not None:
                process.stop()
