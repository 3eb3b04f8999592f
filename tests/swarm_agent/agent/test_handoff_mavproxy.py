"""Operator handoff through MAVProxy, the trusted outside ground station, on the real ArduPlane
firmware and on our SITL (docs/mavlink.md, "Operator handoff"): MAVProxy's ``guided`` go-to to
an aircraft its agent commands is never overridden: the agent sees its target point moved,
stops commanding and says so, the aircraft flies to the operator's point, and the agent waits
until MAVProxy hands GUIDED back with DO_GUIDED_MASTER. MAVProxy signs with the aircraft's key,
as an operator's ground station must once the run has keyed the autopilot. The go-to is sent
just after a reposition, away from the window where the docs say it may be overwritten."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("MAVProxy")

from sim_bridge.swarm.launcher import SwarmRun  # noqa: E402
from sim_bridge.swarm.options import SwarmOptions  # noqa: E402
from swarm_agent.autopilots import arduplane  # noqa: E402
from swarm_agent.config.scenario import load_scenario  # noqa: E402
from swarm_agent.core.frames import enu_to_geodetic  # noqa: E402
from swarm_agent.messages import PeerStatus  # noqa: E402
from tests.conftest import CONFIG, SMALL_SWARM_LEAD_S  # noqa: E402
from tests.firmware import ARDUPLANE, firmware_binary  # noqa: E402
from tests.mavproxy import MavProxy  # noqa: E402
from tests.swarm_agent.agent.conftest import wait_until  # noqa: E402

pytestmark = pytest.mark.slow

SPEEDUP = 5.0
RUNS = {"ours": (CONFIG / "sitl_headon.toml", 80.0), "arduplane": (CONFIG / "arduplane_headon2.toml", 95.0)}  # loiter flown
GO_TO_NORTH_M = 600.0


def _not_commanding(run) -> bool:
    state = run.observer.latest_state(1)
    return state is not None and bool(state.status & PeerStatus.NOT_COMMANDING)


@pytest.mark.parametrize("autopilot", ["ours", ARDUPLANE])
def test_mavproxys_go_to_is_never_overridden_and_the_agent_commands_again_only_when_handed_back(tmp_path, autopilot):
    config, loiter_m = RUNS[autopilot]
    scenario = load_scenario(config)
    options = SwarmOptions(out_dir=tmp_path / "run", speedup=SPEEDUP, duration_s=400.0, progress=False, lead_s=SMALL_SWARM_LEAD_S,
                           autopilot=autopilot, arduplane=firmware_binary() if autopilot == "arduplane" else None)
    with SwarmRun(config, scenario, options) as run:
        run.start()
        run.wait_ready()
        mp = MavProxy(int(run.ground_station_url(1).rsplit(":", 1)[1]), tmp_path, extra=("--streamrate=-1",))
        try:
            mp.expect(r"Detected vehicle 1:1")
            mp.send("module load signing")  # the run signs every autopilot's links: the operator's too
            mp.expect(r"Loaded module signing")
            mp.send(f"signing key {run.ground_station_passphrase(1)}")
            mp.expect(r"Setup signing key")  # before the go-to: unsigned, the autopilot would refuse it
            run.fly(until_s=30.0)
            assert not _not_commanding(run)
            # just after a reposition, a period from the next: a go-to landing within a control
            # period of one may be overwritten unseen (docs/mavlink.md, "What is not covered")
            held = run.observer.latest_state(1).loiter_point_m
            wait_until(lambda: run.observer.latest_state(1).loiter_point_m != held, "a reposition", period_s=0.005)
            here = run.observer.latest_truth(1)
            goal = (here.east_m, here.north_m + GO_TO_NORTH_M)
            lat, lon, _ = enu_to_geodetic(*goal, 0.0, scenario.origin)
            mp.send(f"guided {float(lat):.7f} {float(lon):.7f} 60")
            wait_until(lambda: _not_commanding(run), "the agent to stop commanding")
            handed_off_s = run.sim_time_s()
            run.fly(until_s=handed_off_s + 90.0)  # the lapse, the way there, a lap of the loiter
            late = [t for t in run.observer.truth()[1] if t.sim_time_s > handed_off_s + 60.0]
            assert late and all(t.mode == arduplane.GUIDED for t in late)
            assert max(math.dist(goal, (t.east_m, t.north_m)) for t in late) < 1.3 * loiter_m  # the operator's point
            assert _not_commanding(run)  # GUIDED, and still the operator's

            mp.send("set target_component 191")
            mp.send("long DO_GUIDED_MASTER 1 191")
            mp.expect(r"Got COMMAND_ACK: DO_GUIDED_MASTER: ACCEPTED")
            mp.send("set target_component 1")
            wait_until(lambda: not _not_commanding(run), "the agent to command again")
            run.fly(until_s=run.sim_time_s() + 10.0)
        finally:
            mp.stop()
    stats = json.loads((tmp_path / "run" / "logs" / "agent-1.json").read_text())
    assert stats["phase"] == "ENGAGED"
    assert (stats["counters"]["handoffs"], stats["counters"]["handed_back"]) == (1, 1)
