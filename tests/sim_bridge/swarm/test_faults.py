"""Injected faults (``swarm-sim run --fault``): the spec, and each kind in a real swarm run.

Every run is the two-aircraft head-on conflict; with only injected faults it must exit 0 (no
separation lost), handle the aircraft the fault hits as the failsafes say, and report when the
swarm was whole again."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest

from sim_bridge.swarm.faults import Fault, check_faults, clock_skews, parse_fault, radio_outages
from swarm_agent.config.errors import ConfigError
from tests.conftest import ROOT
from tests.sim_bridge.swarm.test_swarm_run import headon_variant

IDS = (1, 2)


@pytest.mark.parametrize("spec, fault", [
    ("kill:agent-2@20", Fault("kill", "agent", 2, 20.0, None)),
    ("freeze:sitl-1@5.5+2", Fault("freeze", "sitl", 1, 5.5, 2.0)),
    ("cut:agent-1@3+4", Fault("cut", "agent", 1, 3.0, 4.0)),
    ("restart:router@10", Fault("restart", "router", None, 10.0, None)),
    ("starve:core@1+9", Fault("starve", "core", None, 1.0, 9.0)),
    ("skew:sitl-2@8+8=-5", Fault("skew", "sitl", 2, 8.0, 8.0, -5.0)),
])
def test_a_fault_spec_reads_kind_target_time_and_duration(spec, fault):
    assert parse_fault(spec, IDS) == fault
    assert fault.spec == spec


@pytest.mark.parametrize("spec, rule", [
    ("kill agent-2 at 20", "fault_spec"),
    ("melt:agent-2@20", "fault_kind"),
    ("cut:sitl-1@3+4", "fault_target"),
    ("kill:agent-7@20", "fault_target"),
    ("restart:router-1@20", "fault_target"),
    ("freeze:agent-1@20", "fault_duration"),
    ("kill:sitl-1@20+5", "fault_duration"),
    ("skew:sitl-2@8+8", "fault_value"),
    ("skew:sitl-2@8+8=0", "fault_value"),
    ("kill:agent-1@20=3", "fault_value"),
])
def test_a_bad_fault_spec_names_the_rule_it_breaks(spec, rule):
    with pytest.raises(ConfigError) as info:
        parse_fault(spec, IDS)
    assert rule in {v.rule for v in info.value.violations}


def test_a_router_restart_needs_a_router_and_every_fault_must_end_inside_the_run():
    with pytest.raises(ConfigError, match="no router"):
        check_faults([parse_fault("restart:router@5", IDS)], router=False, duration_s=30.0)
    with pytest.raises(ConfigError, match="after the run"):
        check_faults([parse_fault("cut:agent-1@25+10", IDS)], router=False, duration_s=30.0)


def test_cuts_become_the_simulated_radios_outages():
    faults = [parse_fault("cut:agent-1@3+4", IDS), parse_fault("kill:agent-2@5", IDS)]
    assert radio_outages(faults) == ["1:3+4"]


def test_skews_go_to_the_sitl_flying_the_aircraft():
    faults = [parse_fault("skew:sitl-2@8+8=5", IDS)]
    assert clock_skews(faults, [2]) == ["--clock-skew", "2,8,16,5"]
    assert clock_skews(faults, [1]) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly(tmp_path, *faults: str, router: bool = False, ids=IDS):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=30.0)
    if len(ids) == 3:  # a third aircraft far north, out of range of the pair but heard by both
        config.write_text(config.read_text() + """
[[vehicles]]
id = 3
type = "uav"
initial_heading_rad = 0.0
trajectory = { kind = "line", start_m = [-750.0, 4000.0], velocity_m_s = [6.0, 0.0] }
""")
    out = tmp_path / "run"
    # the default lead: a fault's geometry leaves thin margins (the skew's auxiliaries pass 9.7 m
    # outside r^alpha), which a swarm ready late, flying uncommanded meanwhile, can use up
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(out), "--speedup", "5",
           "--no-progress", "--no-plots",
           *(arg for f in faults for arg in ("--fault", f))]
    if router:
        cmd += ["--zenoh-router", f"tcp/127.0.0.1:{_free_port()}"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    agents = {vid: json.loads(p.read_text()) for vid in ids if (p := out / "logs" / f"agent-{vid}.json").exists()}
    report = {f["spec"]: f for f in json.loads((out / "faults.json").read_text())}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["separation_violations"] == 0
    return agents, report, proc.stdout


@pytest.mark.slow
def test_a_killed_agents_aircraft_becomes_a_ghost_to_the_others(tmp_path):
    agents, report, _ = fly(tmp_path, "kill:agent-2@10")
    assert 2 not in agents  # no statistics: it was killed
    assert agents[1]["neighbours"]["ghosts"] == 1
    assert report["kill:agent-2@10"]["applied_s"] >= 10 and report["kill:agent-2@10"]["recovery_s"] is None


@pytest.mark.slow
def test_an_agent_killed_and_restarted_rejoins_and_commands_its_aircraft_again(tmp_path):
    agents, report, _ = fly(tmp_path, "kill:agent-2@10+5")
    assert agents[2]["phase"] == "ENGAGED"  # the restarted agent's statistics
    assert report["kill:agent-2@10+5"]["recovery_s"] is not None
    assert (tmp_path / "run" / "logs" / "agent-2-restart-1.log").exists()


@pytest.mark.slow
def test_a_killed_sitl_leaves_its_agent_with_the_link_lost_and_its_aircraft_a_ghost(tmp_path):
    agents, report, _ = fly(tmp_path, "kill:sitl-2@10")
    assert agents[2]["phase"] == "LINK_LOST"
    assert agents[1]["neighbours"]["ghosts"] == 1
    assert report["kill:sitl-2@10"]["recovery_s"] is None


@pytest.mark.slow
def test_a_frozen_agent_stops_commanding_on_its_telemetry_gap_and_engages_again(tmp_path):
    agents, report, stdout = fly(tmp_path, "freeze:agent-1@8+4")
    assert agents[1]["counters"]["phase_telemetry_stale"] >= 1 and agents[1]["phase"] == "ENGAGED"
    assert agents[2]["neighbours"]["ghost_transitions"] >= 1 and agents[2]["neighbours"]["revived"] >= 1
    assert report["freeze:agent-1@8+4"]["recovery_s"] is not None
    assert "fault freeze:agent-1@8+4: applied at" in stdout


@pytest.mark.slow
def test_a_frozen_sitl_is_a_telemetry_outage_its_agent_recovers_from(tmp_path):
    agents, report, _ = fly(tmp_path, "freeze:sitl-1@8+5")
    assert agents[1]["counters"].get("phase_telemetry_stale", 0) + agents[1]["counters"].get("phase_link_lost", 0) >= 1
    assert agents[1]["phase"] == "ENGAGED"
    assert report["freeze:sitl-1@8+5"]["recovery_s"] is not None


@pytest.mark.slow
def test_a_cut_peer_link_makes_each_a_ghost_to_the_other_until_it_is_back(tmp_path):
    agents, report, _ = fly(tmp_path, "cut:agent-2@10+5")
    for vid in IDS:
        assert agents[vid]["peer_filter"]["dropped_outage"] > 0
        assert agents[vid]["neighbours"]["ghost_transitions"] >= 1 and agents[vid]["neighbours"]["revived"] >= 1
    assert report["cut:agent-2@10+5"]["recovery_s"] is not None


@pytest.mark.slow
def test_after_a_router_restart_the_states_flow_again(tmp_path):
    agents, report, _ = fly(tmp_path, "restart:router@10", router=True)
    assert report["restart:router@10"]["recovery_s"] is not None
    for vid in IDS:
        assert agents[vid]["phase"] == "ENGAGED"


@pytest.mark.slow
def test_a_starved_core_leaves_the_swarm_flying(tmp_path):
    agents, report, _ = fly(tmp_path, "starve:core@5+15")
    assert report["starve:core@5+15"]["recovery_s"] is not None
    assert all(agents[vid]["phase"] == "ENGAGED" for vid in IDS)


@pytest.mark.slow
def test_a_clock_skewed_beyond_the_window_holds_both_aircraft_of_a_pair_until_it_is_right_again(tmp_path):
    agents, report, _ = fly(tmp_path, "skew:sitl-2@8+8=5")
    for vid in IDS:  # each refuses the other's states, 5 s off its own time, beyond the 2 s window;
        # with one peer heard neither can tell whose clock is off, and both hold
        assert agents[vid]["peers"]["dropped"]["out_of_window"] > 0
        assert agents[vid]["counters"]["phase_clock_fault"] >= 1
        assert agents[vid]["neighbours"]["ghost_transitions"] >= 1 and agents[vid]["neighbours"]["revived"] >= 1
        assert agents[vid]["phase"] == "ENGAGED"
    assert report["skew:sitl-2@8+8=5"]["recovery_s"] is not None


@pytest.mark.slow
def test_with_three_aircraft_only_the_one_whose_clock_is_off_holds(tmp_path):
    agents, report, _ = fly(tmp_path, "skew:sitl-2@8+8=5", ids=(1, 2, 3))
    assert agents[2]["counters"]["phase_clock_fault"] >= 1 and agents[2]["phase"] == "ENGAGED"
    for vid in (1, 3):  # each refuses vehicle 2 but hears the other in its window
        assert agents[vid]["peers"]["dropped"]["out_of_window"] > 0
        assert "phase_clock_fault" not in agents[vid]["counters"]
    assert report["skew:sitl-2@8+8=5"]["recovery_s"] is not None


def test_killing_or_freezing_an_agent_that_shares_its_process_is_refused():
    for spec in ("kill:agent-1@5", "freeze:agent-1@5+2"):
        with pytest.raises(ConfigError, match="agents-per-process"):
            check_faults([parse_fault(spec, IDS)], router=False, duration_s=30.0, agents_per_process=2)
    check_faults([parse_fault("cut:agent-1@5+2", IDS)], router=False, duration_s=30.0, agents_per_process=2)
