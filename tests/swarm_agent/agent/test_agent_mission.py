"""``trajectory = { mission = "autopilot", ... }``: the agent takes its track from the mission a
ground station (MAVProxy's ``wp load``) put in its autopilot (the real ArduPlane 4.6.3 SITL and
ours), and refuses to engage without one."""

from __future__ import annotations

import subprocess
import time

import pytest

from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.missions import mission_track
from swarm_agent.config.scenario import load_scenario
from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.core.missions import MissionError
from swarm_agent.exit_codes import EXIT_CONFIG
from swarm_agent.security.keys import generate_keys
from tests.sim_bridge.sitl.sitl_harness import SitlProcess, mavlink
from tests.swarm_agent.agent.conftest import PYTHON, REPO, free_port, make_agent, sitl_args, write_scenario
from tests.swarm_agent.config.test_missions import MISSIONS

pytest.importorskip("MAVProxy")

from tests.mission_upload import AUTOPILOTS, loaded  # noqa: E402

SQUARE = MISSIONS / "square.waypoints"  # home at the scenario's origin (CMAC), waypoints 300 m about it
SPEED_M_S = 5.0
VEHICLE = {"id": 1, "initial_heading_rad": 0.0, "initial_position_m": [-300.0, 0.0],
           "trajectory": {"mission": "autopilot", "speed_m_s": SPEED_M_S, "loop": True}}


@pytest.fixture
def autopilot_and_agent(tmp_path):
    """(SITL process, a function building the agent beside it): the SITL placed as the scenario's vehicle."""
    scenario = load_scenario(write_scenario(tmp_path / "scenario.toml", [VEHICLE]))
    settings = AgentSettings.from_dict({**scenario.sections["agent"], "mission_start_s": time.time() + 1.0})
    sitl = SitlProcess(sitl_args(scenario, 1, settings, 5.0, settings.mission_start_s, None), tmp_path / "sitl.log")
    agents = []

    def agent():
        zenoh = ZenohSettings(mode="peer", listen=(f"tcp/127.0.0.1:{free_port()}",))
        agents.append(make_agent(scenario, 1, settings, f"tcp:127.0.0.1:{sitl.port()}", zenoh))
        return agents[-1]

    yield sitl, agent, scenario
    for a in agents:
        a.peers.close()
        a.autopilot.close()
    sitl.stop()


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
def test_the_agent_takes_its_track_from_the_mission_mavproxy_loaded_into_its_autopilot(autopilot, tmp_path):
    scenario = load_scenario(write_scenario(tmp_path / "scenario.toml", [VEHICLE]))
    # "wait": on the firmware's ground start nothing is to be engaged; the track is taken before
    settings = AgentSettings.from_dict({**scenario.sections["agent"], "engage": "wait"})
    # the launcher's SITL command for the vehicle, less ``python -m sim_bridge.sitl.cli``
    ours = sitl_args(scenario, 1, settings, 5.0, time.time(), None)[3:]
    with loaded(autopilot, SQUARE, scenario.origin, tmp_path, ours) as url:
        zenoh = ZenohSettings(mode="peer", listen=(f"tcp/127.0.0.1:{free_port()}",))
        agent = make_agent(scenario, 1, settings, url, zenoh)
        try:
            agent.start()
        finally:
            agent.peers.close()
            agent.autopilot.close()
    planned = mission_track(SQUARE, scenario.origin, SPEED_M_S, True)
    for t in (0.0, 50.0, 170.0, 400.0):  # along each leg and round the loop
        assert agent.tracks.evaluate(t)[0][0] == pytest.approx(planned.position(t), abs=0.02)


def test_the_agent_refuses_to_engage_when_its_autopilot_has_no_mission(autopilot_and_agent):
    sitl, make, _ = autopilot_and_agent
    agent = make()
    with pytest.raises(MissionError) as exc:
        agent.start()
    assert [v.rule for v in exc.value.violations] == ["mission_empty"]
    assert "the mission of autopilot tcp:127.0.0.1:" in exc.value.source
    gcs = sitl.connect()
    try:
        assert gcs.recv_type("HEARTBEAT").custom_mode != mavlink.PLANE_MODE_GUIDED
    finally:
        gcs.close()


@pytest.mark.slow
def test_swarm_agent_exits_2_naming_the_rule_when_its_autopilot_has_no_mission(autopilot_and_agent, tmp_path):
    sitl, _, _ = autopilot_and_agent
    generate_keys([1], tmp_path / "keys")
    zenoh = tmp_path / "zenoh.toml"
    zenoh.write_text(f'mode = "peer"\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n')
    proc = subprocess.run(
        [PYTHON, "-m", "swarm_agent.cli", "--config", str(tmp_path / "scenario.toml"), "--vehicle", "1",
         "--mavlink", f"tcp:127.0.0.1:{sitl.port()}", "--zenoh", str(zenoh),
         "--peer-key", str(tmp_path / "keys/vehicle-1.key"), "--peer-roster", str(tmp_path / "keys/roster.toml")],
        cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == EXIT_CONFIG, proc.stderr[-2000:]
    assert "[mission_empty] mission: no waypoint besides home" in proc.stderr
