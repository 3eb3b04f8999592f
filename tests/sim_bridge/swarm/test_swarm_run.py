"""Multi-process swarm runs: SITL and agent processes per aircraft, Zenoh on loopback."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim_bridge.swarm.launcher import NotReady, SwarmRun
from sim_bridge.swarm.options import SwarmOptions
from sim_bridge.swarm.sitl_command import sitl_groups, sitl_name, stream_phases
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG, ROOT, SMALL_SWARM_LEAD_S, sigint_as_from_a_terminal


def headon_variant(tmp_path, start_m: float, duration_s: float):
    path = tmp_path / "headon.toml"
    path.write_text(f"""
[scenario]
extends = "{CONFIG / 'sitl_headon.toml'}"
duration_s = {duration_s}

[[vehicles]]
id = 1
type = "uav"
initial_heading_rad = 0.0
trajectory = {{ kind = "line", start_m = [{-start_m}, 0.0], velocity_m_s = [6.0, 0.0] }}

[[vehicles]]
id = 2
type = "uav"
initial_heading_rad = 3.0
trajectory = {{ kind = "line", start_m = [{start_m}, 0.0], velocity_m_s = [-6.0, 0.0] }}
""")
    return path


@pytest.mark.slow
def test_short_swarm_run_gets_ready_stays_separated_and_writes_the_run_output(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(out),
         "--speedup", "10", "--duration", "60", "--no-progress", "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, capture_output=True, text=True, timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["mode"] == "swarm" and metrics["separation_violations"] == 0
    assert metrics["duration_s"] == pytest.approx(60.0, abs=0.1)
    for name in ("timeseries.csv", "trajectories.png", "separation.png", "tracking_error.png",
                 "logs/agent-1.log", "logs/agent-2.json", "logs/sitl-1.log", "logs/sitl-2.tlog"):
        assert (out / name).stat().st_size > 0, name


@pytest.mark.slow
def test_a_lead_too_short_for_the_processes_to_start_is_warned_of_naming_the_option(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(tmp_path / "r"),
         "--speedup", "5", "--duration", "20", "--no-progress", "--no-plots", "--lead", "0.1"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "uncommanded until then: give its processes a longer --lead than 0.1 s" in proc.stderr


def test_sitl_processes_group_aircraft_of_one_speed_in_id_order():
    scenario = load_scenario(CONFIG / "paper8.toml")  # four fast aircraft, four slow ones
    speed = {v.id: v.params.speed_m_s for v in scenario.vehicles}
    groups = sitl_groups(scenario, 3)
    assert sorted(vid for g in groups for vid in g) == sorted(speed)
    assert all(len(g) <= 3 and len({speed[v] for v in g}) == 1 and g == sorted(g) for g in groups)
    assert len(groups) == 4  # 3 + 1 of each speed
    assert sorted(sitl_groups(scenario, 1)) == [[vid] for vid in sorted(speed)]


def test_the_sitl_processes_stream_phases_are_spread_evenly_over_the_period():
    groups = sitl_groups(load_scenario(CONFIG / "paper8.toml"), 3)
    assert stream_phases(groups) == [0.0, 0.25, 0.5, 0.75]
    assert stream_phases([[1]]) == [0.0]


def test_sitl_process_names_say_which_aircraft_they_fly():
    assert [sitl_name(ids) for ids in ([4], [3, 4, 5], [1, 5])] == ["sitl-4", "sitl-3-5", "sitl-1_5"]


@pytest.mark.slow
def test_shared_sitl_process_and_area_cells_fly_the_head_on_conflict_clear(tmp_path):
    """Both aircraft in one SITL process; peers keyed by 1.6 km area cells, so that the agents,
    4 km apart (cells -2 and 1), hear each other only from when their cells touch."""
    out = tmp_path / "run"
    config = headon_variant(tmp_path, start_m=2000.0, duration_s=360.0)
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(out), "--speedup", "20",
         "--no-progress", "--aircraft-per-sitl", "2", "--set", "agent.peer_area_cell_m=1600",
         "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, capture_output=True, text=True, timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["separation_violations"] == 0
    assert metrics["min_vehicle_distance_m"] < 1545.0  # they did meet within radio range
    assert (out / "logs" / "sitl-1-2.log").exists() and not (out / "logs" / "sitl-1.log").exists()
    assert all((out / "logs" / f"sitl-{vid}.tlog").stat().st_size > 0 for vid in (1, 2))
    one, two = (json.loads((out / "logs" / f"agent-{vid}.json").read_text()) for vid in (1, 2))
    assert 0 < one["peers"]["received"] < two["peers"]["published"] - 100  # over 5 s not delivered
    assert one["neighbours"]["accepted"] > 0


def test_area_cells_too_small_for_the_radio_range_are_refused_before_anything_starts(tmp_path):
    overrides = ["agent.peer_area_cell_m=1000"]  # R = 1545 m
    scenario = load_scenario(CONFIG / "sitl_headon.toml", overrides)
    with pytest.raises(ConfigError, match=r"agent\.peer_area_cell_m: 1000 m would miss peers in range"):
        SwarmRun(CONFIG / "sitl_headon.toml", scenario, SwarmOptions(out_dir=tmp_path / "run"), overrides=overrides)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_the_local_mesh_runs_on_unix_sockets_that_are_removed_after_the_run(tmp_path):
    import tomllib

    config = headon_variant(tmp_path, start_m=1500.0, duration_s=2.0)
    run = SwarmRun(config, load_scenario(config), SwarmOptions(out_dir=tmp_path / "run", speedup=5.0, progress=False,
                                                               lead_s=SMALL_SWARM_LEAD_S))
    with run:
        run.start()
        run.wait_ready()
        run.fly()
    zenoh = tomllib.loads((tmp_path / "run" / "logs" / "zenoh-1.toml").read_text())
    endpoints = [*zenoh["listen"], *zenoh["connect"]]
    assert endpoints and all(e.startswith("unixsock-stream/") for e in endpoints)
    socket_dir = Path(zenoh["listen"][0].split("/", 1)[1]).parent
    assert len(str(socket_dir)) < 60  # far inside sun_path's 107 bytes whatever --out is
    assert not socket_dir.exists()


@pytest.mark.slow
def test_a_swarm_run_signs_and_checks_every_state_with_keys_made_for_it_and_removed_after(tmp_path):
    config = headon_variant(tmp_path, start_m=1500.0, duration_s=3.0)
    # the default lead: 0.6 s of wall time is all of this run, gone if its agents start late
    run = SwarmRun(config, load_scenario(config), SwarmOptions(out_dir=tmp_path / "run", speedup=5.0, progress=False))
    with run:
        run.start()
        keys = run._keys_dir
        assert sorted(p.name for p in keys.iterdir()) == ["roster.toml", "vehicle-1.key", "vehicle-2.key"]
        run.wait_ready()
        run.fly()
        recorded = run.observer.states()
    assert not keys.exists()
    assert all(len(recorded[vid]) > 10 for vid in (1, 2))
    for vid in (1, 2):
        peers = json.loads((tmp_path / "run" / "logs" / f"agent-{vid}.json").read_text())["peers"]
        assert peers["authenticated"] and peers["delivered"] > 10
        refused = ("unsigned", "unknown_key", "revoked", "out_of_window", "replayed", "bad_signature")
        assert {reason: peers["dropped"][reason] for reason in refused} == dict.fromkeys(refused, 0)


@pytest.mark.slow
def test_not_ready_in_time_names_what_is_missing(tmp_path):
    scenario = load_scenario(CONFIG / "sitl_headon.toml")
    options = SwarmOptions(out_dir=tmp_path / "run", speedup=1.0, ready_timeout_s=0.5, lead_s=5.0, progress=False)
    with SwarmRun(CONFIG / "sitl_headon.toml", scenario, options) as run:
        run.start()
        with pytest.raises(NotReady, match="vehicle 1: .*") as info:
            run.wait_ready()
    assert "vehicle 2" in str(info.value)


@pytest.mark.slow
def test_a_bank_limit_the_agents_would_refuse_is_refused_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(out),
         "--no-progress", "--set", "agent.bank_limit_deg=10"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "vehicles[id=1]: omega_bar" in proc.stderr and "vehicles[id=2]: omega_bar" in proc.stderr
    assert not out.exists()


def _child_pids(pid: int) -> list[int]:
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


@pytest.mark.slow
def test_an_agent_dying_mid_run_ends_swarm_sim_with_status_4_and_its_log(tmp_path):
    out = tmp_path / "run"
    launcher = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(out),
         "--speedup", "5", "--duration", "20", "--no-progress", "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        for line in launcher.stderr:
            if line.startswith("swarm ready"):
                break
        agent_2 = [pid for pid in _child_pids(launcher.pid)
                   if "sim_bridge.agents.sim_agent" in (cmd := Path(f"/proc/{pid}/cmdline").read_text().split("\0"))
                   and cmd[cmd.index("--vehicle") + 1] == "2"]
        assert len(agent_2) == 1
        os.killpg(agent_2[0], signal.SIGKILL)
        stderr = launcher.stderr.read()
        assert launcher.wait(timeout=120) == 4, stderr[-2000:]
    finally:
        launcher.kill()
    assert "agent-2 exited with status" in stderr and "its log ends" in stderr
    assert (out / "metrics.json").exists()  # what was recorded is still written


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_ctrl_c_or_a_sigterm_on_the_launcher_leaves_no_process_behind(tmp_path, stop):
    out = tmp_path / "run"
    stderr_path = tmp_path / "launcher.err"
    with open(stderr_path, "w") as stderr:
        launcher = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(out),
             "--speedup", "2", "--duration", "600", "--no-progress", "--lead", str(SMALL_SWARM_LEAD_S)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=stderr, text=True, preexec_fn=sigint_as_from_a_terminal,
        )
    children: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while "swarm ready" not in stderr_path.read_text():
            assert time.monotonic() < deadline and launcher.poll() is None, "swarm never got going"
            time.sleep(0.2)
        time.sleep(1.0)  # into the flight
        children = _descendants(launcher.pid)
        assert len(children) >= 4
        launcher.send_signal(stop)
        launcher.communicate(timeout=60)
        deadline = time.monotonic() + 5.0  # the launcher waited for them: only the reaping is left
        while (left := [pid for pid in children if _alive(pid)]) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:  # whatever happened, none of them outlives the test
        if launcher.poll() is None:
            launcher.kill()
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    err = stderr_path.read_text()
    assert launcher.returncode == 130, err[-2000:]
    assert left == []
    assert (out / "metrics.json").exists(), err[-3000:]
    flown = json.loads((out / "metrics.json").read_text())["duration_s"]
    assert 0 < flown < 60, "the report covers what was flown, not the planned 600 s"


def _descendants(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-e", "-o", "pid=,ppid="], capture_output=True, text=True).stdout.split()
    parent = dict(zip(map(int, out[0::2]), map(int, out[1::2])))
    found, frontier = [], {pid}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier}
        found += sorted(frontier)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] if Path(f"/proc/{pid}/stat").exists() else "X"
    return state != "Z"


@pytest.mark.slow
@pytest.mark.parametrize("endpoint", ["udp/127.0.0.1:7447", "tcp/127.0.0.1", "router"])
def test_a_zenoh_router_endpoint_that_is_not_tcp_or_tls_with_a_port_is_refused_before_anything_starts(tmp_path, endpoint):
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "sitl_headon.toml"), "--out", str(tmp_path / "o"),
         "--zenoh-router", endpoint],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "--zenoh-router" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_with_a_router_every_session_is_its_client(tmp_path):
    import tomllib

    config = headon_variant(tmp_path, start_m=1500.0, duration_s=2.0)
    endpoint = "tcp/127.0.0.1:%d" % _free_port()
    run = SwarmRun(config, load_scenario(config), SwarmOptions(out_dir=tmp_path / "run", speedup=5.0, progress=False,
                                                               zenoh_router=endpoint, lead_s=SMALL_SWARM_LEAD_S))
    with run:
        run.start()
        run.wait_ready()
        run.fly()
        names = [c.name for c in run.children]
    assert "router" in names
    for name in ("zenoh-1.toml", "zenoh-2.toml", "zenoh-sitl.toml"):
        settings = tomllib.loads((tmp_path / "run" / "logs" / name).read_text())
        assert settings["mode"] == "client" and settings["connect"] == [endpoint], name


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_an_intruder_of_the_scenario_reaches_every_agent_through_its_sitls_adsb_list(tmp_path):
    path = tmp_path / "intruded.toml"
    path.write_text(f"""
[scenario]
extends = "{CONFIG / 'sitl_headon.toml'}"

[[intruders]]
icao_address = 0xA1B2C3
altitude_m = 100.0
trajectory = {{ kind = "line", start_m = [0.0, -2000.0], velocity_m_s = [0.0, 40.0] }}
""")
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(path), "--out", str(out),
         "--speedup", "10", "--duration", "30", "--no-progress", "--no-plots", "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, capture_output=True, text=True, timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    for vid in (1, 2):
        stats = json.loads((out / "logs" / f"agent-{vid}.json").read_text())
        assert stats["traffic"]["tracks"] == 1, stats["traffic"]
        assert not stats["traffic"]["dropped"]  # none refused; before the first position some go uncounted as traffic:
        assert {k for k in stats["autopilot"] if k.startswith("traffic_")} <= {"traffic_before_own_time"}


@pytest.mark.slow
def test_an_intruder_crossing_four_aircraft_on_our_sitl_is_avoided_by_every_one(tmp_path):
    # config/intruder_crossing4.toml: 2 m/s, within the type's bound of 2.4 m/s (Theorem 13.1)
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "intruder_crossing4.toml"), "--out", str(out),
         "--speedup", "10", "--duration", "300", "--no-progress", "--no-plots",
         "--lead", str(SMALL_SWARM_LEAD_S)],
        cwd=ROOT, capture_output=True, text=True, timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    (intruder,) = metrics["intruders"]
    assert intruder["losses_sampled"] == 0 and intruder["min_distance_m"] > intruder["safe_distance_m"]
    assert len(intruder["min_distance_by_vehicle_m"]) == 4
    assert metrics["separation_violations"] == 0 and metrics["aux_violations"] == 0
    for vid in (1, 2, 3, 4):
        stats = json.loads((out / "logs" / f"agent-{vid}.json").read_text())
        assert stats["traffic"]["tracks"] == 1 and stats["traffic"]["alerting"] == []
        assert not any(stats["traffic"]["alerts"].values())  # within the bound: nothing to alert of
