"""Tracks from ground-station missions in the simulators: a scenario whose tracks are a .plan and
a .waypoints file flies through swarm-sim run (SITL and agent processes) and swarm-sim batch; a
track only the autopilot holds (mission = "autopilot") is refused by both, naming the vehicle."""

import json
import subprocess
import sys

import numpy as np
import pytest

from sim_bridge.output.run_files import load_run
from swarm_agent.config.scenario import load_scenario
from swarm_agent.exit_codes import EXIT_CONFIG
from tests.conftest import CONFIG, ROOT

pytestmark = pytest.mark.slow

MISSIONS_SCENARIO = CONFIG / "sitl_headon_missions.toml"


def swarm_sim(*args, timeout_s=240):
    return subprocess.run([sys.executable, "-m", "sim_bridge.cli", *map(str, args), "--no-progress"], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s)


def desired_tracks_recorded(out):
    """Each aircraft's recorded desired positions against the scenario's tracks at the recorded times."""
    record, _ = load_run(out)
    tracks = load_scenario(MISSIONS_SCENARIO).tracks()
    planned = np.stack([tracks.evaluate(float(t))[0] for t in record.t_s])
    return record.desired_position_m, planned


def test_a_scenario_of_mission_files_flies_through_a_swarm_run_on_the_planned_tracks(tmp_path):
    out = tmp_path / "run"
    proc = swarm_sim("run", MISSIONS_SCENARIO, "--out", out, "--speedup", "10", "--duration", "40")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((out / "metrics.json").read_text())["separation_violations"] == 0
    recorded, planned = desired_tracks_recorded(out)
    assert recorded == pytest.approx(planned, abs=0.01)


def test_a_scenario_of_mission_files_flies_through_the_batch_simulator(tmp_path):
    out = tmp_path / "batch"
    proc = swarm_sim("batch", MISSIONS_SCENARIO, "--out", out, "--duration", "60", "--no-plots")
    assert proc.returncode == 0, proc.stderr[-3000:]
    recorded, planned = desired_tracks_recorded(out)
    assert recorded == pytest.approx(planned, abs=0.01)


@pytest.mark.parametrize("command", ["run", "batch"])
def test_an_autopilot_mission_is_refused_before_anything_flies_naming_the_vehicle(tmp_path, command):
    scenario = tmp_path / "autopilot.toml"
    scenario.write_text(f"""
[scenario]
extends = "{MISSIONS_SCENARIO}"

[[vehicles]]
id = 1
type = "uav"
initial_heading_rad = 0.0
initial_position_m = [-1500.0, 0.0]
trajectory = {{ mission = "autopilot", speed_m_s = 6.0 }}
""")
    proc = swarm_sim(command, scenario, "--out", tmp_path / "out", timeout_s=60)
    assert proc.returncode == EXIT_CONFIG
    assert "[autopilot_mission] vehicles[id=1].trajectory" in proc.stderr and f"swarm-sim {command}" in proc.stderr
    assert not (tmp_path / "out").exists()
