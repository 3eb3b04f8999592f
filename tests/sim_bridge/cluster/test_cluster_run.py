"""A swarm run on a two-node Dask cluster (swarm-sim run --backend dask): a scheduler and two
workers, each worker in a network namespace of its own joined to the launcher's by a bridge, so
that nothing but TCP between addresses joins the nodes. Needs root and ``ip netns``."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from sim_bridge.cluster.run import HEARTBEAT_S, MIN_LAUNCHER_SILENCE_S, check_cluster_options
from sim_bridge.swarm.options import SwarmOptions
from swarm_agent.exit_codes import EXIT_CONFIG, EXIT_PROCESS_FAILED
from tests.conftest import ROOT
from tests.sim_bridge.swarm.test_swarm_run import headon_variant

SUBNET = "10.232.7"
LAUNCHER_IP = f"{SUBNET}.1"
NODE_IPS = (f"{SUBNET}.2", f"{SUBNET}.3")
SCHEDULER_PORT = 8786


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@pytest.fixture(scope="module")
def namespaces():
    if shutil.which("ip") is None:
        pytest.skip("no 'ip' command (iproute2) on this machine")
    tag = f"swc{os.getpid() % 100000}"
    bridge, made = f"{tag}br", []
    try:
        try:
            _ip("link", "add", bridge, "type", "bridge")
        except (subprocess.CalledProcessError, PermissionError) as exc:
            pytest.skip(f"network namespaces not permitted here: {getattr(exc, 'stderr', exc)}")
        _ip("addr", "add", f"{LAUNCHER_IP}/24", "dev", bridge)
        _ip("link", "set", bridge, "up")
        for k, node_ip in enumerate(NODE_IPS):
            ns = f"{tag}n{k}"
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("link", "add", f"{ns}h", "type", "veth", "peer", "name", f"{ns}n")
            _ip("link", "set", f"{ns}h", "master", bridge)
            _ip("link", "set", f"{ns}h", "up")
            _ip("link", "set", f"{ns}n", "netns", ns)
            _ip("netns", "exec", ns, "ip", "addr", "add", f"{node_ip}/24", "dev", f"{ns}n")
            _ip("netns", "exec", ns, "ip", "link", "set", f"{ns}n", "up")
            _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        yield made
    finally:
        for ns in made:
            subprocess.run(["ip", "link", "del", f"{ns}h"], capture_output=True)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", bridge], capture_output=True)


@pytest.fixture(scope="module")
def cluster(namespaces, tmp_path_factory):
    """A scheduler on the bridge and a worker in each namespace: the scheduler's address."""
    logs = tmp_path_factory.mktemp("dask")
    address = f"tcp://{LAUNCHER_IP}:{SCHEDULER_PORT}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", LAUNCHER_IP,
                               "--port", str(SCHEDULER_PORT), "--no-dashboard"],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(logs / "scheduler.log", "w"),
                              start_new_session=True)]
    for ns, node_ip in zip(namespaces, NODE_IPS):
        procs.append(subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "distributed.cli.dask_worker", address,
             "--host", node_ip, "--nthreads", "1", "--no-nanny", "--no-dashboard",
             "--local-directory", str(logs / ns)],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=open(logs / f"{ns}.log", "w"), start_new_session=True))
    try:
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(len(NODE_IPS), timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)


def _run(config, out, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(out),
                           "--speedup", "5", "--no-progress", *extra], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def runs(cluster, tmp_path_factory):
    """The same head-on encounter flown on the cluster and on this machine."""
    tmp = tmp_path_factory.mktemp("cluster-run")
    config = headon_variant(tmp, start_m=750.0, duration_s=30.0)
    on_cluster = _run(config, tmp / "cluster", "--backend", "dask", "--scheduler", cluster)
    assert on_cluster.returncode == 0, on_cluster.stderr[-3000:]
    here = _run(config, tmp / "local")
    assert here.returncode == 0, here.stderr[-3000:]
    return tmp / "cluster", tmp / "local"


@pytest.mark.slow
def test_each_node_flies_its_share_of_the_aircraft_from_its_own_address(runs):
    nodes = json.loads((runs[0] / "logs" / "cluster.json").read_text())["nodes"]
    assert sorted(node["host"] for node in nodes) == sorted(NODE_IPS)
    assert sorted(vid for node in nodes for vid in node["vehicles"]) == [1, 2]
    assert all(len(node["vehicles"]) == 1 and node["router"].startswith(f"tcp/{node['host']}:") for node in nodes)
    assert not any(node["abandoned"] for node in nodes)


@pytest.mark.slow
def test_a_cluster_run_writes_the_run_output_of_one_machine(runs):
    on_cluster, here = runs
    assert sorted(p.name for p in on_cluster.iterdir()) == sorted(p.name for p in here.iterdir())
    cluster_metrics, local_metrics = (json.loads((d / "metrics.json").read_text()) for d in runs)
    assert cluster_metrics.keys() == local_metrics.keys() and cluster_metrics["params"] == local_metrics["params"]
    for m in (cluster_metrics, local_metrics):
        assert m["separation_violations"] == 0 and m["aux_violations"] == 0
        assert m["min_vehicle_distance_m"] < m["params"]["R_m"]  # they met: the encounter was flown


@pytest.mark.slow
def test_every_node_brings_back_the_logs_of_its_processes(runs):
    logs = runs[0] / "logs"
    for vid in (1, 2):
        assert (logs / f"agent-{vid}.log").exists() and (logs / f"sitl-{vid}.tlog").stat().st_size > 0
    assert {p.name for p in logs.glob("router-node*.log")} == {"router-node0.log", "router-node1.log"}


@pytest.mark.slow
def test_agents_on_different_nodes_hear_each_other_signed(runs):
    for vid in (1, 2):
        agent = json.loads((runs[0] / "logs" / f"agent-{vid}.json").read_text())
        assert agent["phase"] == "ENGAGED"
        assert agent["peers"]["authenticated"] and agent["neighbours"]["accepted"] > 0
        assert agent["peers"]["dropped"]["bad_signature"] == 0


@pytest.mark.slow
def test_a_node_stops_its_aircraft_when_the_launcher_dies(cluster, tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=600.0)
    launcher = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(tmp_path / "r"),
                                 "--no-progress", "--backend", "dask", "--scheduler", cluster,
                                 "--launcher-silence", str(MIN_LAUNCHER_SILENCE_S)],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for line in launcher.stderr:
            if line.startswith("swarm ready"):
                break
        assert _node_processes(), "no SITL or agent process on the nodes"
        launcher.kill()  # no stop event, no heartbeat
        launcher.wait(timeout=10)
        deadline = time.monotonic() + 60
        while _node_processes() and time.monotonic() < deadline:
            time.sleep(1)
        assert not _node_processes(), "the nodes kept flying after the launcher died"
    finally:
        if launcher.poll() is None:
            launcher.kill()


@pytest.mark.slow
def test_a_sitl_that_exits_on_a_node_ends_the_run_naming_its_node(cluster, tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=600.0)
    launcher = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "run", str(config), "--out", str(tmp_path / "r"),
                                 "--no-progress", "--no-plots", "--backend", "dask", "--scheduler", cluster],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in launcher.stderr:
            if line.startswith("swarm ready"):
                break
        (sitl,) = _node_processes("sim_bridge.sitl.cli .*--sysid 2 ")
        os.kill(int(sitl), signal.SIGKILL)
        _, err = launcher.communicate(timeout=120)
        assert launcher.returncode == EXIT_PROCESS_FAILED
        assert "node 1: sitl-2 exited" in err
        assert json.loads((tmp_path / "r" / "metrics.json").read_text())["duration_s"] < 600.0
        assert not _node_processes()
    finally:
        if launcher.poll() is None:
            launcher.kill()


def _node_processes(pattern: str = "") -> list[str]:
    """The SITL and agent processes the cluster's nodes started (their files are under
    swarm-node*), whose command line also matches ``pattern``."""
    found = subprocess.run(["pgrep", "-f", f"{pattern}.*swarm-node[0-9]" if pattern else "swarm-node[0-9]"],
                           capture_output=True, text=True).stdout.split()
    return [pid for pid in found if int(pid) != os.getpid()]


def test_what_the_cluster_backend_cannot_do_is_refused_by_option():
    options = SwarmOptions(out_dir=ROOT, backend="dask", zenoh_router="tcp/127.0.0.1:7447", faults=("kill",), nodes=0,
                           launcher_silence_s=HEARTBEAT_S)
    rules = {v.rule for v in check_cluster_options(options, "arduplane")}
    assert rules == {"cluster_faults", "cluster_autopilot", "cluster_router", "positive", "launcher_silence"}
    assert check_cluster_options(SwarmOptions(out_dir=ROOT, backend="dask"), "ours") == []


@pytest.mark.slow
def test_faults_are_refused_on_the_cluster_backend_naming_the_option(tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=30.0)
    proc = _run(config, tmp_path / "r", "--backend", "dask", "--fault", "kill:agent-1@5")
    assert proc.returncode == EXIT_CONFIG and "--fault" in proc.stderr and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_scheduler_that_cannot_be_reached_is_a_clear_error(tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=30.0)
    proc = _run(config, tmp_path / "r", "--backend", "dask", "--scheduler", "tcp://127.0.0.1:9", "--ready-timeout", "3")
    assert proc.returncode == EXIT_PROCESS_FAILED
    assert "--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_cluster_options_are_refused_on_the_local_backend(tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=30.0)
    for option in (["--nodes", "2"], ["--launcher-silence", "10"]):
        proc = _run(config, tmp_path / "r", *option)
        assert proc.returncode == EXIT_CONFIG and option[0] in proc.stderr and not (tmp_path / "r").exists()
