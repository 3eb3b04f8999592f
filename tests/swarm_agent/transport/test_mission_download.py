"""A mission planned in a ground station reaches the agent: MAVProxy's ``wp load`` of a
Mission Planner file uploads it to the autopilot (the real ArduPlane 4.6.3 SITL and ours), and
the agent's own link downloads the same waypoints (AutopilotLink.download_mission, ArduPlane.mission)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.arduplane_firmware import FirmwareOptions, FirmwareSitl, Home, free_instance
from sim_bridge.sitl.launch import command
from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.config.missions import read_mission
from swarm_agent.core.frames import CMAC
from swarm_agent.core.missions import track_from_items
from swarm_agent.transport.mavlink_link import AutopilotSettings
from tests.firmware import firmware_binary
from tests.sim_bridge.sitl.sitl_harness import SitlProcess
from tests.swarm_agent.config.test_missions import MISSIONS

pytest.importorskip("MAVProxy")

from tests.mavproxy import MavProxy  # noqa: E402

SQUARE = MISSIONS / "square.waypoints"  # home at CMAC, four waypoints 300 m about it


@pytest.fixture
def uploaded(request, tmp_path):
    """The square uploaded by MAVProxy's ``wp load`` to that autopilot: the agent's link URL.

    MAVProxy holds the ground station's link (the firmware's SERIAL0); the agent downloads over
    the companion's (SERIAL1), or over our SITL's one endpoint."""
    firmware = ours = None
    if request.param == "arduplane":
        firmware = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(50), speedup=5,
                                                home=Home(CMAC.lat_deg, CMAC.lon_deg, CMAC.alt_m)),
                                log_path=tmp_path / "arduplane.log").start()
        port, agent_url = firmware.options.port, f"tcp:127.0.0.1:{firmware.options.companion_port}"
    else:
        ours = SitlProcess(command(["--speedup", "5", "--sysid", "1"]), tmp_path / "sitl.log")
        port = ours.port()
        agent_url = f"tcp:127.0.0.1:{port}"
    mp = MavProxy(port, tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Received \d+ parameters")  # the firmware is set up by then, its mission storage too
        mp.send(f"wp load {SQUARE}")
        mp.expect(r"Sent all 5 waypoints")
        yield agent_url
    finally:
        mp.stop()
        for autopilot in (firmware, ours):
            if autopilot is not None:
                autopilot.stop()


@pytest.mark.parametrize("uploaded", ["arduplane", "our_sitl"], indirect=True)
def test_a_mission_loaded_by_mavproxy_downloads_to_the_agent_as_its_waypoints(uploaded):
    link = ArduPlane(AutopilotSettings(url=uploaded, system_id=1), CMAC)
    try:
        link.open()
        link.wait_heartbeat(30.0)
        downloaded = link.mission()
    finally:
        link.close()
    planned = read_mission(SQUARE)
    assert [(i.seq, i.command, i.frame) for i in downloaded] == [(i.seq, i.command, i.frame) for i in planned]
    for got, want in zip(downloaded, planned):
        assert (got.lat_deg, got.lon_deg, got.alt_m) == pytest.approx((want.lat_deg, want.lon_deg, want.alt_m),
                                                                      abs=1e-7)
    flown = np.array(track_from_items(downloaded, CMAC, 10.0, True, "autopilot").terms[0].waypoints_m)
    assert flown == pytest.approx(np.array(track_from_items(planned, CMAC, 10.0, True, "file").terms[0].waypoints_m),
                                  abs=0.02)
