"""The agent flying through MAVProxy, as beside a real autopilot whose link a ground station shares.

MAVProxy holds the autopilot's link and forwards it to the agent (``--out``), the way a
companion computer is often wired. It is told to leave the stream rates alone
(``--streamrate=-1``): the streams are the link's, shared by both, and MAVProxy asks for its
own 4 Hz whenever it (re)connects to the autopilot, which after the agent's request would slow
the agent's telemetry.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time

import pytest

pytest.importorskip("MAVProxy")

from swarm_agent.config.agent_settings import AgentSettings  # noqa: E402
from swarm_agent.config.scenario import load_scenario  # noqa: E402
from swarm_agent.security.keys import generate_keys  # noqa: E402
from tests.swarm_agent.agent.conftest import GUIDED_TIMEOUT_S, PYTHON, REPO, VEHICLE_1, free_port, sitl_args, write_scenario  # noqa: E402
from tests.mavproxy import MavProxy  # noqa: E402
from tests.sim_bridge.sitl.sitl_harness import SitlProcess, mavlink  # noqa: E402

pytestmark = pytest.mark.slow

SPEEDUP = 5.0
CRUISE_M_S = 10.0  # the SITL's own cruise airspeed; the scenario flies at 12 m/s


def test_the_agent_flies_through_mavproxy_streams_commands_and_setpoints(tmp_path):
    scenario_path = write_scenario(tmp_path / "scenario.toml", [VEHICLE_1])
    scenario = load_scenario(scenario_path)
    epoch = time.time() + 1.5
    sitl = SitlProcess(sitl_args(scenario, 1, AgentSettings(), SPEEDUP, epoch, None, ("--airspeed", str(CRUISE_M_S))),
                       tmp_path / "sitl.log")
    agent_port = free_port()
    generate_keys([1], tmp_path / "keys")
    zenoh = tmp_path / "zenoh.toml"
    zenoh.write_text(f'mode = "peer"\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n')
    mp = agent = None
    try:
        mp = MavProxy(sitl.port(), tmp_path, extra=(f"--out=udpout:127.0.0.1:{agent_port}", "--streamrate=-1"))
        mp.expect(r"Detected vehicle 1:1")
        agent = subprocess.Popen(
            [PYTHON, "-m", "swarm_agent.cli", "--config", str(scenario_path), "--vehicle", "1",
             "--mavlink", f"udpin:127.0.0.1:{agent_port}", "--zenoh", str(zenoh), "--mission-start", repr(epoch),
             "--stats", str(tmp_path / "stats.json"),
             "--peer-key", str(tmp_path / "keys/vehicle-1.key"), "--peer-roster", str(tmp_path / "keys/roster.toml")],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=open(tmp_path / "agent.log", "w"),
        )
        gcs = sitl.connect()
        # the mode, the speed and the setpoints all reached the autopilot through MAVProxy
        gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == mavlink.PLANE_MODE_GUIDED, 60,
                 "GUIDED selected by the agent")
        gcs.set_interval(mavlink.MAVLINK_MSG_ID_VFR_HUD, 10)
        gcs.wait(lambda m: m.get_type() == "VFR_HUD" and abs(m.airspeed - 12.0) < 0.2, 30, "the scenario's airspeed")
        flown = gcs.collect(GUIDED_TIMEOUT_S + 5.0, "HEARTBEAT")  # longer than the SITL's setpoint timeout
        assert flown and all(m.custom_mode == mavlink.PLANE_MODE_GUIDED for m in flown)
        assert agent.poll() is None, (tmp_path / "agent.log").read_text()[-2000:]
        agent.send_signal(signal.SIGINT)
        assert agent.wait(timeout=30) == 0, (tmp_path / "agent.log").read_text()[-2000:]
    finally:
        if agent is not None and agent.poll() is None:
            agent.kill()
        if mp is not None:
            mp.stop()
        sitl.stop()
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["phase"] == "ENGAGED"
    assert stats["timing"]["ticks"] >= 0.8 * 20.0 * (GUIDED_TIMEOUT_S + 5.0)  # positions at the control rate
