"""Several agents in one process (swarm-sim run --agents-per-process K): each flies as its own
daemon would, beside the others, on one Zenoh session and one thread."""

import json
import re
import subprocess
import sys

import pytest

from sim_bridge.agents import agent_host
from swarm_agent.exit_codes import EXIT_CONFIG
from tests.conftest import CONFIG, ROOT, SMALL_SWARM_LEAD_S
from tests.sim_bridge.swarm.test_swarm_run import headon_variant

IDS = (1, 2)


def fly_shared(tmp_path, *extra: str) -> tuple[dict, dict]:
    config = headon_variant(tmp_path, start_m=750.0, duration_s=30.0)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(out), "--speedup", "5",
         "--no-progress", "--no-plots", "--agents-per-process", "2", "--lead", str(SMALL_SWARM_LEAD_S), *extra],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    agents = {vid: json.loads((out / "logs" / f"agent-{vid}.json").read_text()) for vid in IDS}
    return agents, json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def shared_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("shared")
    agents, metrics = fly_shared(tmp, "--aircraft-per-sitl", "2")  # one SITL: their telemetry comes together
    return tmp / "run", agents, metrics


@pytest.mark.slow
def test_agents_sharing_a_process_fly_the_head_on_conflict_clear(shared_run):
    _, agents, metrics = shared_run
    assert metrics["separation_violations"] == 0 and metrics["min_vehicle_distance_m"] < metrics["params"]["R_m"]
    assert all(agents[vid]["phase"] == "ENGAGED" for vid in IDS)


@pytest.mark.slow
def test_the_process_has_one_log_and_each_agent_its_own_statistics(shared_run):
    out, agents, _ = shared_run
    assert (out / "logs" / "agents-1-2.log").exists() and not (out / "logs" / "agent-1.log").exists()
    assert [agents[vid]["vehicle_id"] for vid in IDS] == list(IDS)


@pytest.mark.slow
def test_agents_of_one_process_hear_each_other_only_through_zenoh_and_signed(shared_run):
    _, agents, _ = shared_run
    for vid in IDS:
        peers = agents[vid]["peers"]
        assert peers["authenticated"] and peers["delivered"] > 0
        assert agents[vid]["neighbours"]["accepted"] > 0
        assert peers["dropped"]["own_id"] == 0 and peers["dropped"]["bad_signature"] == 0


@pytest.mark.slow
def test_the_process_receives_its_agents_states_once_and_flies_them_on_the_compiled_controller(shared_run):
    out, agents, _ = shared_run
    assert all(agents[vid]["peers"]["shared_intake"] for vid in IDS)
    assert "the agents fly on the compiled controller" in (out / "logs" / "agents-1-2.log").read_text()


@pytest.mark.slow
def test_the_agents_whose_telemetry_comes_together_run_the_controller_as_one_batch(shared_run):
    out, _, _ = shared_run
    found = re.search(r"the agents' (\d+) controller rows ran in (\d+) calls", (out / "logs" / "agents-1-2.log").read_text())
    assert found, "no batch was counted"
    rows, calls = int(found[1]), int(found[2])
    assert calls < rows <= 2 * calls  # most of the two agents' ticks in one call, none with more rows than agents


@pytest.mark.slow
def test_each_agent_sets_its_own_echo_aside(shared_run):
    _, agents, _ = shared_run
    for vid in IDS:
        peers = agents[vid]["peers"]
        assert peers["published"] - 5 <= peers["echoed"] <= peers["published"]


@pytest.mark.slow
def test_a_frozen_sitl_is_an_outage_for_its_own_agent_only(tmp_path):
    agents, _ = fly_shared(tmp_path, "--fault", "freeze:sitl-1@8+5")
    one, two = agents[1]["counters"], agents[2]["counters"]
    assert one.get("phase_telemetry_stale", 0) + one.get("phase_link_lost", 0) >= 1
    assert agents[1]["phase"] == "ENGAGED"
    assert two.get("phase_telemetry_stale", 0) + two.get("phase_link_lost", 0) == 0


@pytest.mark.slow
def test_a_run_with_agents_sharing_processes_behind_a_tls_router_is_refused(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(tmp_path / "r"),
         "--agents-per-process", "2", "--zenoh-router", "tls/127.0.0.1:7999"],
        cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_CONFIG
    assert "--agents-per-process" in proc.stderr and not (tmp_path / "r").exists()


def test_an_agent_is_named_by_its_vehicle_and_its_autopilot():
    assert agent_host.agent_endpoint("3=tcp:127.0.0.1:5780") == (3, "tcp:127.0.0.1:5780")
    with pytest.raises(Exception, match="VID=MAVLINK_URL"):
        agent_host.agent_endpoint("tcp:127.0.0.1:5780")


def test_a_vehicle_given_twice_is_refused_before_anything_opens(tmp_path, capsys):
    code = agent_host.main(["--config", str(CONFIG / "sitl_headon.toml"), "--agent", "1=tcp:127.0.0.1:1",
                            "--agent", "1=tcp:127.0.0.1:2", "--zenoh", str(tmp_path / "none.toml")])
    assert code == EXIT_CONFIG and "each vehicle once" in capsys.readouterr().err
