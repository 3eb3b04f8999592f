"""A swarm run on a Dask cluster (``swarm-sim run --backend dask``): the launcher's side.

The launcher places the aircraft on the cluster's workers in blocks of ids, gives each node
its plan (sim_bridge/cluster/plan.py) as one long task (sim_bridge/cluster/node.py), and joins
the run as a Zenoh client of node 0's router. Readiness, the record, ``metrics.json`` and the
plots come from what it observes there, exactly as on one machine; the nodes' logs come back
into ``logs/`` when they stop, and ``logs/cluster.json`` says which node flew what.

Every host's clock must be synchronised (NTP, PTP): the epoch is a Unix time all SITLs share.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

from sim_bridge.cluster.node import Channels, fly_node
from sim_bridge.cluster.plan import NodePlan, place, portable_scenario
from sim_bridge.swarm.agent_command import agent_options
from sim_bridge.swarm.launcher import SwarmRun
from sim_bridge.swarm.mavlink_keys import KEY_FILE, key_path
from sim_bridge.swarm.observer import SwarmObserver
from sim_bridge.swarm.processes import ProcessFailed
from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.security.keys import generate_keys
from swarm_agent.security.peer_auth import PeerVerifier

log = logging.getLogger(__name__)

BACKENDS = ("local", "dask")
HEARTBEAT_S = 2.0  # the launcher's heartbeat period; a node stops after NodePlan.launcher_silence_s without one
MIN_LAUNCHER_SILENCE_S = 3 * HEARTBEAT_S  # shorter, a late heartbeat on a busy host would stop a live run
POLL_S = 0.1  # how often the launcher looks for the nodes' reports while they start
RESULT_TIMEOUT_S = 120.0  # wall seconds for the nodes to stop and return their logs


def check_cluster_options(options, autopilot: str) -> list[Violation]:
    """What a cluster run cannot do yet, each named by its option."""
    out = []
    if options.faults:
        out.append(Violation("cluster_faults", "--fault: faults are injected on one machine only (--backend local)"))
    if autopilot != "ours":
        out.append(Violation("cluster_autopilot", f"--autopilot {autopilot}: the dask backend flies our SITL only"))
    if options.zenoh_router is not None:
        out.append(Violation("cluster_router", "--zenoh-router: the dask backend starts a router on every node itself"))
    if options.nodes is not None and options.nodes < 1:
        out.append(Violation("positive", f"--nodes: must be >= 1, got {options.nodes}"))
    silence = options.launcher_silence_s
    if silence is not None and not silence >= MIN_LAUNCHER_SILENCE_S:
        out.append(Violation("launcher_silence", f"--launcher-silence: must be >= {MIN_LAUNCHER_SILENCE_S:g} s (three "
                                                 f"heartbeats: one late must not stop a live run), got {silence:g}"))
    if importlib.util.find_spec("distributed") is None:
        out.append(Violation("cluster_extra", "--backend dask: needs Dask's distributed (pip install "
                                              "'swarm-adapter[cluster]')"))
    return out


class ClusterRun(SwarmRun):
    """A :class:`SwarmRun` whose processes run on a Dask cluster's workers."""

    def __init__(self, config_path: Path, scenario: Scenario, options, overrides=()):
        super().__init__(config_path, scenario, options, overrides)
        problems = check_cluster_options(options, self.autopilot)
        if problems:
            raise ConfigError(problems, "swarm run")
        self.run_key = f"swarm-run-{uuid.uuid4().hex[:12]}"
        self._channels = Channels(self.run_key)
        self._client = None
        self._local_cluster = None
        self._futures: list = []
        self._workers: list[str] = []
        self._nodes: list[dict] = []  # per node: worker, host, vehicles, router, processes
        self._exits: dict[str, str] = {}  # child name -> report, from every node
        self._reports = None  # the channel of the nodes' reports, once started
        self._beating = threading.Event()
        self._stopped = False

    @property
    def failures(self) -> dict[str, str]:
        return dict(self._exits)

    def process_count(self) -> int:
        return sum(len(node.get("processes", ())) for node in self._nodes)

    # --- start -------------------------------------------------------------------------

    def start(self) -> None:
        self.out_logs.mkdir(parents=True, exist_ok=True)
        self._socket_dir = Path(tempfile.mkdtemp(prefix="swarm-cluster-"))
        ids = sorted(v.id for v in self.scenario.vehicles)
        verifier = None
        if self.security.authenticated:  # a fresh key per aircraft, each sent only to its node
            self._keys_dir = self._socket_dir / "keys"
            roster = generate_keys(ids, self._keys_dir)
            verifier = PeerVerifier(roster, self.swarm_id, self.security.window_s, self.security.max_verifications_per_peer)
        self._make_mavlink_keys(ids)  # each aircraft's MAVLink key, too, only to its node
        self._client = self._connect()
        self._workers = self._choose_workers()
        scenario_toml, files = portable_scenario(self.config_path, self.overrides)
        self._reports = self._channels.reports  # made once: each channel object is a call to the scheduler
        self._channels.heartbeat.set(0)
        threading.Thread(target=self._beat, name="cluster-heartbeat", daemon=True).start()
        for k, (worker, vids) in enumerate(zip(self._workers, place(ids, len(self._workers)))):
            plan = self._plan(k, vids, scenario_toml, files)
            self._nodes.append({"node": k, "worker": worker, "vehicles": list(vids)})
            self._futures.append(self._client.submit(fly_node, plan, workers=[worker], allow_other_workers=False,
                                                     pure=False, key=f"{self.run_key}-node-{k}"))
        for report in self._await("router"):
            self._nodes[report["node"]].update(host=report["host"], router=report["endpoint"])
        first_router = self._nodes[0]["router"]
        self.observer = SwarmObserver(ZenohSettings(mode="client", connect=(first_router,)), self.swarm_id,
                                      verifier).open()
        self.epoch_unix_s = self._wall_at_epoch = time.time() + self.options.lead_s
        self._channels.epoch.set(self.epoch_unix_s)
        for report in self._await("started"):
            node = self._nodes[report["node"]]
            node["processes"] = report["processes"]
            self._autopilot_urls.update({int(vid): url for vid, url in report["mavlink"].items()})
        self._write_cluster_file()
        self._write_view_attachment(first_router, False)

    def _connect(self):
        """A client of ``--scheduler``, or of a local cluster of ``--nodes`` (default 2) worker
        processes on loopback."""
        from distributed import Client, LocalCluster

        if self.options.scheduler is None:
            self._local_cluster = LocalCluster(n_workers=self.options.nodes or 2, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address=None)
            return Client(self._local_cluster)
        try:
            return Client(self.options.scheduler, timeout=self.options.ready_timeout_s)
        except (OSError, ValueError) as exc:  # unreachable, or not an address
            raise ProcessFailed(f"--scheduler {self.options.scheduler}: cannot reach the Dask scheduler: {exc}") from None

    def _choose_workers(self) -> list[str]:
        """``--nodes`` workers (default: every worker the scheduler has), by address; never more
        than there are aircraft."""
        wanted = self.options.nodes
        if wanted is not None:
            try:
                self._client.wait_for_workers(wanted, timeout=self.options.ready_timeout_s)
            except TimeoutError:
                have = len(self._client.scheduler_info()["workers"])
                raise ProcessFailed(f"--nodes {wanted}: the scheduler has {have} worker(s) after "
                                    f"{self.options.ready_timeout_s:g} s") from None
        workers = sorted(self._client.scheduler_info()["workers"])
        if not workers:
            raise ProcessFailed("the Dask scheduler has no workers")
        return workers[:min(wanted or len(workers), len(self.scenario.vehicles))]

    def _plan(self, k: int, vids: tuple[int, ...], scenario_toml: str, files: dict[str, bytes]) -> NodePlan:
        node_files, secret = dict(files), []
        if self._keys_dir is not None:
            node_files["keys/roster.toml"] = (self._keys_dir / "roster.toml").read_bytes()
            for vid in vids:
                name = f"keys/vehicle-{vid}.key"
                node_files[name] = (self._keys_dir / f"vehicle-{vid}.key").read_bytes()
                secret.append(name)
        if self._mavlink_keys_dir is not None:
            for vid in vids:
                name = f"mavlink/{KEY_FILE.format(vid)}"
                node_files[name] = key_path(self._mavlink_keys_dir, vid).read_bytes()
                secret.append(name)
        o = self.options
        return NodePlan(index=k, run_key=self.run_key, vehicle_ids=vids, scenario_toml=scenario_toml, files=node_files,
                        secret_files=tuple(secret), aircraft_per_sitl=o.aircraft_per_sitl,
                        agents_per_process=o.agents_per_process, speedup=o.speedup,
                        authenticated=self._keys_dir is not None, mavlink_signing=self._mavlink_keys_dir is not None,
                        agent_args=tuple(agent_options(o, ())),
                        start_timeout_s=o.ready_timeout_s,
                        **({} if o.launcher_silence_s is None else {"launcher_silence_s": o.launcher_silence_s}))

    def _await(self, kind: str) -> list[dict]:
        """One report of ``kind`` from every node (exits that come first are kept for
        check_children); a node whose task failed, or silence past the ready timeout, ends the run."""
        got: dict[int, dict] = {}
        deadline = time.monotonic() + self.options.ready_timeout_s
        while len(got) < len(self._futures):
            self._check_nodes()
            # polled, not a get with a timeout: the scheduler logs every get that times out as an error
            if self._reports.qsize() == 0:
                if time.monotonic() > deadline:
                    waiting = sorted(set(range(len(self._futures))) - set(got))
                    raise ProcessFailed(f"node(s) {waiting} sent no {kind!r} report within "
                                        f"{self.options.ready_timeout_s:g} s")
                time.sleep(POLL_S)
                continue
            report = self._reports.get()
            if report["kind"] == "exit":
                self._exit(report)
            elif report["kind"] == kind:
                got[report["node"]] = report
        return [got[k] for k in sorted(got)]

    def _beat(self) -> None:
        count = 0
        while not self._beating.wait(HEARTBEAT_S):
            count += 1
            try:
                self._channels.heartbeat.set(count)
            except Exception as exc:  # the scheduler went away: the nodes will find it so too
                log.warning("cluster heartbeat: %s", exc)

    def _write_cluster_file(self) -> None:
        (self.out_logs / "cluster.json").write_text(json.dumps(
            {"backend": "dask", "scheduler": self._client.scheduler.address, "run_key": self.run_key,
             "nodes": self._nodes}, indent=2))

    # --- run ---------------------------------------------------------------------------

    def check_children(self) -> None:
        """As on one machine: a SITL that exits on any node ends the run, an agent's is reported;
        a node whose task ended before the run did ends it too."""
        self._check_nodes()
        while self._reports.qsize() > 0:
            report = self._reports.get()
            if report["kind"] == "exit":
                self._exit(report)

    def _exit(self, report: dict) -> None:
        name, text = report["name"], f"node {report['node']}: {report['report']}"
        self._exits[name] = text
        if name.startswith("sitl"):
            raise ProcessFailed(text)
        log.error("%s", text)
        print(f"error: {text}", file=sys.stderr)

    def _check_nodes(self) -> None:
        for k, future in enumerate(self._futures):
            if future.done() and not self._stopped:
                error = future.exception() if future.status == "error" else "it returned before the run ended"
                raise ProcessFailed(f"node {k} ({self._workers[k]}): {error}")

    def ground_station_url(self, vid: int) -> str:
        """The aircraft's SITL endpoint, on its node's loopback (``logs/cluster.json`` names the node)."""
        return self._autopilot_urls[vid]

    # --- stop --------------------------------------------------------------------------

    def stop(self) -> None:
        """Tell every node to stop, bring their logs into ``logs/``, and leave the cluster."""
        if self._stopped:
            return
        self._stopped = True
        self._beating.set()
        if self._client is not None:
            try:
                self._channels.stop.set()
                self._collect()
            finally:
                self._client.close()
                if self._local_cluster is not None:
                    self._local_cluster.close()
        self._leave()

    def _collect(self) -> None:
        from distributed import wait

        try:
            wait(self._futures, timeout=RESULT_TIMEOUT_S, return_when="ALL_COMPLETED")
        except TimeoutError:
            pass  # those not finished are reported below
        for k, future in enumerate(self._futures):
            if future.status != "finished":
                log.error("node %d returned no logs: %s", k, future.exception() if future.status == "error" else future.status)
                continue
            result = future.result()
            for name, content in result["files"].items():
                (self.out_logs / name).write_bytes(content)
            self._nodes[k]["abandoned"] = result["abandoned"]
        if self._client is not None and self._nodes:
            self._write_cluster_file()
