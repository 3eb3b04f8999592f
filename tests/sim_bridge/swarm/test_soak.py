"""swarm-sim soak (sim_bridge/swarm/soak.py): the fault schedule drawn from a seed, the processes
judged for growth, and a soak flown by real processes."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import pytest

from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.swarm.faults import check_faults, parse_fault
from sim_bridge.swarm.soak import (GROWTH_MIB, SOAK_FAULTS, ProcessRecord, ProcessSampler, SoakSettings, deadlines,
                                   draw_faults, kind_of)
from swarm_agent.config.errors import ConfigError
from tests.conftest import CONFIG, ROOT

IDS = list(range(1, 9))
HOUR = SoakSettings(hours=1.0)


def test_the_same_seed_draws_the_same_schedule_and_another_seed_another():
    assert draw_faults(IDS, HOUR, router=True) == draw_faults(IDS, HOUR, router=True)
    assert draw_faults(IDS, HOUR, router=True) != draw_faults(IDS, SoakSettings(hours=1.0, seed=1), router=True)


def test_faults_on_one_target_never_overlap_and_all_end_before_the_quiet_end():
    faults = draw_faults(IDS, SoakSettings(hours=5.0), router=True)
    by_target: dict[tuple, list] = {}
    for f in faults:
        by_target.setdefault(("link" if f.kind == "cut" else f.target, f.vehicle_id), []).append(f)
        assert HOUR.warm_up_s <= f.at_s and f.end_s < 5 * 3600.0 - HOUR.quiet_end_s
    for same in by_target.values():
        for a, b in zip(same, same[1:]):
            assert b.at_s > a.end_s


def test_the_schedule_keeps_about_its_rate_and_draws_every_kind():
    settings = SoakSettings(hours=10.0, faults_per_min=2.0)
    faults = draw_faults(IDS, settings, router=True)
    arrivals = 2.0 * (settings.duration_s - settings.warm_up_s - settings.quiet_end_s) / 60.0
    assert 0.7 * arrivals < len(faults) <= 1.05 * arrivals  # a few arrivals fall on a busy target
    assert set(Counter(kind_of(f) for f in faults)) == set(SOAK_FAULTS)


def test_router_restarts_are_drawn_only_with_a_router():
    assert not any(f.kind == "restart" for f in draw_faults(IDS, HOUR, router=False))
    assert any(f.kind == "restart" for f in draw_faults(IDS, HOUR, router=True))


def test_agents_sharing_processes_are_neither_killed_nor_frozen_alone():
    faults = draw_faults(IDS, HOUR, router=False, agents_alone=False)
    assert faults and not any(f.target == "agent" and f.kind in ("kill", "freeze") for f in faults)
    check_faults(faults, router=False, duration_s=HOUR.duration_s, agents_per_process=4)


def test_every_drawn_fault_is_one_a_swarm_run_takes():
    faults = draw_faults(IDS, HOUR, router=True)
    assert [parse_fault(f.spec, IDS) for f in faults] == faults
    check_faults(faults, router=True, duration_s=HOUR.duration_s)


def test_a_killed_agent_may_be_restarted_but_a_killed_sitl_may_not():
    assert parse_fault("kill:agent-3@20+10", IDS).end_s == 30.0
    with pytest.raises(ConfigError, match="fault_duration"):
        parse_fault("kill:sitl-3@20+10", IDS)


@pytest.mark.parametrize("kwargs, rule", [({"hours": 0.0}, "hours"), ({"hours": float("nan")}, "hours"),
                                          ({"hours": 1.0, "faults_per_min": -1.0}, "faults"),
                                          ({"hours": 0.01}, "hours")])
def test_soak_settings_refuse_naming_the_rule(kwargs, rule):
    with pytest.raises(ConfigError) as info:
        SoakSettings(**kwargs)
    assert [v.rule for v in info.value.violations] == [rule]


def _sampler(*records: ProcessRecord) -> ProcessSampler:
    sampler = ProcessSampler(SoakSettings(hours=1.0))
    sampler.records = {r.name: r for r in records}
    return sampler


def test_a_process_whose_memory_or_descriptors_grow_is_told_from_one_that_holds():
    mib = 1024
    steady = ProcessRecord("agent-1", 1, 0.0, [(0.0, 20 * mib, 30), (60.0, 80 * mib, 40), (3600.0, 85 * mib, 41)])
    leaking = ProcessRecord("agent-2", 2, 0.0, [(60.0, 80 * mib, 40), (3600.0, (80 + GROWTH_MIB + 9) * mib, 40)])
    fds = ProcessRecord("sitl-3", 3, 0.0, [(60.0, 50 * mib, 20), (3600.0, 50 * mib, 30)])
    short = ProcessRecord("agent-4-restart-1", 4, 3000.0, [(3060.0, 80 * mib, 40), (3600.0, 200 * mib, 90)])
    report = {p["name"]: p for p in _sampler(steady, leaking, fds, short).report()}
    assert (report["agent-1"]["judged"], report["agent-1"]["grew"]) == (True, False)  # its warm-up is not growth
    assert report["agent-1"]["rss_mib"] == [80.0, 85.0]
    assert report["agent-2"]["grew"] and report["sitl-3"]["grew"]
    assert (report["agent-4-restart-1"]["judged"], report["agent-4-restart-1"]["grew"]) == (False, False)


def test_a_peak_the_process_gives_back_is_not_growth_but_memory_held_to_the_end_is():
    mib = 1024
    rises = [(60.0, 100 * mib, 40), (120.0, 140 * mib, 40), (180.0, 140 * mib, 40)]  # a freeze's backlog read at once
    burst = ProcessRecord("agent-1", 1, 0.0, rises + [(240.0, 101 * mib, 40), (300.0, 101 * mib, 40),
                                                      (360.0, 140 * mib, 40), (900.0, 102 * mib, 40)])
    held = ProcessRecord("agent-2", 2, 0.0, rises + [(240.0, 140 * mib, 40), (900.0, 141 * mib, 40)])
    report = {p["name"]: p for p in _sampler(burst, held).report()}
    assert (report["agent-1"]["grew"], report["agent-1"]["rss_mib"], report["agent-1"]["peak_rss_mib"]) == \
        (False, [100.0, 101.0], 140.0)
    assert report["agent-2"]["grew"] and report["agent-2"]["rss_mib"] == [100.0, 140.0]


def test_the_launcher_is_judged_less_the_record_it_keeps(monkeypatch):
    import sim_bridge.swarm.soak as soak

    sampler = ProcessSampler(SoakSettings(hours=1.0))
    resident = iter([60 * 1024, 100 * 1024, 140 * 1024])
    monkeypatch.setattr(soak, "read_process", lambda pid: (next(resident), 50))
    sampler.sample(0.0, [], record_bytes=0)  # starting: not yet settled
    sampler.sample(60.0, [], record_bytes=0)
    sampler.sample(3600.0, [], record_bytes=40 * 1024 * 1024)  # all of its growth is the record
    (report,) = sampler.report()
    assert report["rss_mib"] == [100.0, 100.0] and (report["judged"], report["grew"]) == (True, False)


def test_a_soak_says_the_host_fell_behind_when_more_than_one_tick_in_a_hundred_missed():
    def agents(*missed):
        return [{"timing": {"ticks": 1000, "deadline_misses": m}} for m in missed]

    assert deadlines(agents(5, 15)) == {"ticks": 2000, "missed": 20, "host_behind": False}
    assert deadlines(agents(5, 16))["host_behind"]


def test_a_sitl_takes_several_clock_skews_for_one_aircraft():
    config = VehicleConfig(sysid=1, clock_skews=((10.0, 20.0, 5.0), (30.0, 40.0, -2.0)))
    assert [config.utc_skew_s(t) for t in (5.0, 15.0, 25.0, 35.0, 40.0)] == [0.0, 5.0, 0.0, -2.0, 0.0]


@pytest.mark.slow
def test_ten_simulated_minutes_of_loop8_under_random_faults_keep_separation_and_every_process_steady(tmp_path):
    """At x2, which two cores keep with a core starved: at x3 they miss ticks by the percent, and
    what the soak then finds is the host's. Seed 0 at three faults a minute draws 21, of every kind
    but a router restart (there is no router)."""
    out = tmp_path / "soak"
    proc = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "soak", str(CONFIG / "loop8.toml"), "--out", str(out),
                           "--hours", str(10 / 60), "--faults", "3", "--speedup", "2", "--aircraft-per-sitl", "4",
                           "--no-progress", "--no-plots"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    report = json.loads((out / "soak.json").read_text())
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "warning: [turn_rate_budget]" in proc.stderr  # loop8's, told as swarm-sim run tells them
    assert report["separation"]["separation_violations"] == 0
    assert report["faults"]["applied"] == report["faults"]["scheduled"] >= 15
    assert set(report["faults"]["by_kind"]) == set(SOAK_FAULTS) - {"restart:router"}
    assert report["recovery_s"]["unrecovered"] == []
    judged = [p for p in report["processes"] if p["judged"]]
    assert len(judged) >= 8 and report["grew"] == [] and report["failed"] == []
    restarted = [p.name for p in (out / "logs").glob("agent-*-restart-*.log")]
    assert len(restarted) == report["faults"]["by_kind"]["kill:agent"]
