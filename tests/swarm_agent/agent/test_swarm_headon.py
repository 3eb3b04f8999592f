"""Two aircraft head-on through the whole stack: two SITLs, two agent processes, Zenoh, the launcher.

Reference (swarm-sim batch on the same scenario): min vehicle distance 609 m, one conflict
(54.8 s to 220.5 s inside h_alpha), final tracking errors 32.9 m and 10.7 m.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from tests.conftest import SMALL_SWARM_LEAD_S
from tests.swarm_agent.agent.conftest import GUIDED_TIMEOUT_S, PYTHON, R_B_M, REPO, write_scenario

pytestmark = pytest.mark.slow

HEADON_900 = [
    {"id": 1, "initial_heading_rad": 0.0,
     "trajectory": {"kind": "line", "start_m": [-900.0, 0.0], "velocity_m_s": [6.0, 0.0]}},
    {"id": 2, "initial_heading_rad": 3.0,
     "trajectory": {"kind": "line", "start_m": [900.0, 0.0], "velocity_m_s": [-6.0, 0.0]}},
]


def test_two_agents_head_on_keep_separation_and_converge(tmp_path):
    config = write_scenario(tmp_path / "headon900.toml", HEADON_900, name="headon900",
                            scenario={"duration_s": 420.0},
                            # see tests.swarm_agent.agent.conftest.py sitl_args: 3 s is 0.3 s wall at speed-up 10
                            sitl={"guided_timeout_s": GUIDED_TIMEOUT_S})
    out = tmp_path / "run"
    proc = subprocess.run(
        [PYTHON, "-m", "sim_bridge.cli", "run", str(config), "--out", str(out), "--speedup", "10",
         "--no-progress", "--no-plots", "--ready-timeout", "90", "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=REPO, capture_output=True, text=True, timeout=400,
    )
    logs = "\n".join(f"--- {p.name}\n" + "\n".join(p.read_text(errors="replace").splitlines()[-10:])
                     for p in sorted((out / "logs").glob("*.log"))) if (out / "logs").is_dir() else ""
    assert proc.returncode == 0, f"{proc.stdout}\n{proc.stderr}\n{logs}"
    print(proc.stdout)
    m = json.loads((out / "metrics.json").read_text())
    assert m["mode"] == "swarm" and m["duration_s"] == pytest.approx(420.0)
    r = m["params"]["r_m"]
    assert m["separation_violations"] == 0 and m["aux_violations"] == 0
    assert m["min_vehicle_distance_m"] > r
    assert m["min_vehicle_distance_m"] > 300.0  # batch: 609 m; far from the 20 m limit
    assert m["min_aux_distance_m"] > m["params"]["r_alpha_m"]
    assert m["conflicts"], "the two never came within h_alpha: no avoidance was exercised"
    assert m["conflicts"][0]["start_s"] < 150.0
    for v in m["vehicles"]:
        assert v["final_tracking_error_m"] < R_B_M, v
        # the recorder pairs 20 Hz truth with the shared (float32) auxiliaries interpolated onto one
        # grid, so the exact flag aux_offset_within_r_b can trip on centimetres: allow 1 m
        assert v["max_aux_offset_m"] <= v["r_b_m"] + 1.0, v
        assert v["max_abs_turn_rate_rad_s"] <= v["turn_rate_limit_rad_s"] + 1e-3
    # the agents really flew the whole run in GUIDED and exchanged states
    for vid in (1, 2):
        stats = json.loads((out / "logs" / f"agent-{vid}.json").read_text())
        assert stats["phase"] == "ENGAGED", stats
        assert stats["counters"].get("phase_engaged") == 1, stats
        assert stats["neighbours"]["accepted"] > 1000, stats
        assert stats["autopilot"]["setpoints"] > 0.25 * 20 * 420, stats  # 20 Hz less skipped samples
