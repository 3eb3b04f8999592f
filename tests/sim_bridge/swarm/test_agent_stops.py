"""An agent that stops mid-encounter, on the real ArduPlane firmware and on our SITL alike
(docs/mavlink.md, "When the agent stops"): killed (SIGKILL), its aircraft ends in the loiter its
ghost says, within the ghost radius of the loiter point it last shared, and the other keeps
separation from it; frozen (SIGSTOP) for 20 s of flight and let go, the same meanwhile, and then
it commands again, its GUIDED target point still its own."""

from __future__ import annotations

import math

import pytest

from sim_bridge.swarm.agent_stops import fly_with_an_agent_stopped
from swarm_agent.autopilots import arduplane
from tests.conftest import CONFIG, SMALL_SWARM_LEAD_S
from tests.firmware import ARDUPLANE, firmware_binary

pytestmark = pytest.mark.slow

SPEEDUP = 10.0
RUNS = {"ours": (CONFIG / "sitl_headon.toml", 330.0), "arduplane": (CONFIG / "arduplane_headon2.toml", 280.0)}


def _fly(tmp_path, autopilot: str, stop: str):
    config, duration_s = RUNS[autopilot]
    return fly_with_an_agent_stopped(config, tmp_path / "run", autopilot=autopilot, stop=stop, speedup=SPEEDUP,
                                     duration_s=duration_s, lead_s=SMALL_SWARM_LEAD_S,
                                     arduplane=firmware_binary() if autopilot == "arduplane" else None)


def _assert_separation_kept(run) -> None:
    assert run.metrics["separation_violations"] == 0
    assert run.metrics["min_vehicle_distance_m"] > run.safe_distance_m


@pytest.mark.parametrize("autopilot", ["ours", ARDUPLANE])
def test_a_killed_agents_aircraft_loiters_where_its_ghost_says_and_the_other_keeps_clear(tmp_path, autopilot):
    run = _fly(tmp_path, autopilot, "kill")
    assert "agent-2" in run.failures and "exited" in run.failures["agent-2"]
    assert run.last_heard.loiter_point_m is not None and run.last_heard.ghost_radius_m > 0.0
    assert all(t.mode == arduplane.GUIDED for t in run.after(2))  # never a mode change
    assert run.stray_m() <= run.last_heard.ghost_radius_m
    # it settles into a loiter around the point
    last_lap = [t for t in run.truth[2] if t.sim_time_s > run.truth[2][-1].sim_time_s - 30.0]
    radii = [math.dist(run.last_heard.loiter_point_m, (t.east_m, t.north_m)) for t in last_lap]
    assert max(radii) - min(radii) < 0.5 * max(radii)
    _assert_separation_kept(run)
    # the survivor heard it, kept it as a ghost, and stayed clear of the whole ghost disc
    assert run.agent_stats[1]["neighbours"]["ghosts"] == 1
    assert run.clearance_m(1) > run.safe_distance_m


@pytest.mark.parametrize("autopilot", ["ours", ARDUPLANE])
def test_a_frozen_agent_lets_its_aircraft_loiter_and_then_commands_again(tmp_path, autopilot):
    run = _fly(tmp_path, autopilot, "freeze")
    assert not run.failures
    assert run.stray_m(until_s=run.stopped_s + run.freeze_s) <= run.last_heard.ghost_radius_m
    _assert_separation_kept(run)
    # let go, it found its aircraft still in GUIDED with its own target point: no handoff, and
    # it commands again
    frozen = run.agent_stats[2]
    assert frozen["phase"] == "ENGAGED"
    assert frozen["counters"].get("handoffs", 0) == 0 and frozen["counters"]["phase_telemetry_stale"] >= 1
