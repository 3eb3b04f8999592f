"""One node of a cluster run: a long Dask task that starts, watches and stops the processes of
its aircraft (sim_bridge/cluster/run.py is the launcher's side; docs/cluster.md).

On its worker the task

1. writes the scenario, missions and its aircraft's keys (peer-state and MAVLink) in a private
   directory of its own;
2. starts ``swarm-router`` on the worker's address (node 0's first; every other router connects
   to it, so that the clients of any router hear those of all) and reports the endpoint;
3. waits for the run's epoch from the launcher, then starts its SITLs and their agents, Zenoh
   clients of its own router, with the same command lines as a run on one machine;
4. reports every child that exits, until the launcher says stop, or its heartbeat has been
   silent for ``launcher_silence_s`` (a launcher that died must not leave aircraft flying);
5. stops its agents, then its SITLs, then its router, and returns their logs.
"""

from __future__ import annotations

import shutil
import socket
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from sim_bridge.cluster.plan import SCENARIO_FILE, NodePlan
from sim_bridge.sitl import launch
from sim_bridge.swarm.agent_command import (agent_command, agent_groups, agent_host_command, agent_process_name,
                                      agents_session_name)
from sim_bridge.swarm.options import swarm_sections
from sim_bridge.swarm.processes import ROUTER_START_S, ProcessFailed, Supervisor
from sim_bridge.swarm.mavlink_keys import SITL_KEY_STORE
from sim_bridge.swarm.sitl_command import sitl_command, sitl_groups, sitl_name
from swarm_agent.config.scenario import load_scenario
from swarm_agent.config.zenoh_settings import ZenohSettings, write_zenoh_settings
from swarm_agent.security.keys import write_private
from swarm_agent.transport.zenoh_router import READY_LINE as ROUTER_READY

POLL_S = 0.5  # how often the node looks at its children and the launcher's stop


@dataclass(frozen=True)
class Channels:
    """A run's coordination channels on the Dask scheduler, named after its key."""

    run_key: str

    def _name(self, what: str) -> str:
        return f"{self.run_key}-{what}"

    @property
    def first_router(self):  # node 0's router endpoint, for the others' routers to connect to
        from distributed import Variable
        return Variable(self._name("router"))

    @property
    def epoch(self):  # the swarm's simulated time 0, a Unix time, set by the launcher
        from distributed import Variable
        return Variable(self._name("epoch"))

    @property
    def heartbeat(self):  # a count the launcher raises while it lives
        from distributed import Variable
        return Variable(self._name("heartbeat"))

    @property
    def stop(self):
        from distributed import Event
        return Event(self._name("stop"))

    @property
    def reports(self):  # node -> launcher: {"node", "kind": "router" | "started" | "exit", ...}
        from distributed import Queue
        return Queue(self._name("reports"))


def fly_node(plan: NodePlan) -> dict:
    """The node's part of the run, start to end: ``{"node", "host", "files", "abandoned"}``,
    ``files`` its logs by name."""
    from distributed import get_worker

    host = urlsplit(get_worker().address).hostname
    channels = Channels(plan.run_key)
    base = Path(tempfile.mkdtemp(prefix=f"swarm-node{plan.index}-"))
    logs = base / "logs"
    logs.mkdir()
    _write_files(base, plan)
    supervisor = Supervisor(logs)
    abandoned = False
    try:
        upstream = None if plan.index == 0 else channels.first_router.get(timeout=plan.start_timeout_s)
        router = _start_router(supervisor, host, upstream, plan.index)
        if plan.index == 0:
            channels.first_router.set(router)
        channels.reports.put({"node": plan.index, "kind": "router", "endpoint": router, "host": host})
        epoch = channels.epoch.get(timeout=plan.start_timeout_s)
        endpoints = _start_aircraft(supervisor, plan, base, router, float(epoch))
        channels.reports.put({"node": plan.index, "kind": "started", "host": host, "mavlink": endpoints,
                              "processes": [c.name for c in supervisor.children]})
        abandoned = not _watch(supervisor, channels, plan)
    finally:
        supervisor.stop(("agent", "sitl", "router"))
        files = {p.name: p.read_bytes() for p in sorted(logs.iterdir()) if p.is_file()}
        shutil.rmtree(base, ignore_errors=True)
    return {"node": plan.index, "host": host, "files": files, "abandoned": abandoned}


def _write_files(base: Path, plan: NodePlan) -> None:
    (base / SCENARIO_FILE).write_text(plan.scenario_toml, encoding="utf-8")
    for name, content in plan.files.items():
        path = base / name
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        if name in plan.secret_files:
            write_private(path, content.decode("utf-8"))
        else:
            path.write_bytes(content)


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _start_router(supervisor: Supervisor, host: str, upstream: str | None, index: int) -> str:
    """``swarm-router`` on the worker's address (a free port: another may take one between the
    probe and the bind, hence three tries); its endpoint."""
    name = f"router-node{index}"
    for attempt in range(3):
        endpoint = f"tcp/[{host}]:{_free_port(host)}" if ":" in host else f"tcp/{host}:{_free_port(host)}"
        cmd = [sys.executable, "-m", "swarm_agent.router", "--listen", endpoint]
        if upstream is not None:
            cmd += ["--connect", upstream]
        child = supervisor.spawn(name if attempt == 0 else f"{name}-{attempt}", cmd)
        if child.wait_line(ROUTER_READY, ROUTER_START_S):
            return endpoint
        supervisor.stop((child.name,))
    raise ProcessFailed(f"node {index}: swarm-router did not start on {host}:\n{child.tail()}")


def _start_aircraft(supervisor: Supervisor, plan: NodePlan, base: Path, router: str, epoch: float) -> dict[int, str]:
    """The node's SITLs, then its agents beside them: the agents' MAVLink URLs by vehicle id."""
    scenario = load_scenario(base / SCENARIO_FILE)
    sections = swarm_sections(scenario)
    logs = supervisor.log_dir
    client = ZenohSettings(mode="client", connect=(router,))
    truth_file = logs / f"zenoh-sitl-node{plan.index}.toml"
    write_zenoh_settings(truth_file, client)
    endpoints: dict[int, str] = {}
    mavlink_keys = base / "mavlink" if plan.mavlink_signing else None
    for vids in sitl_groups(scenario, plan.aircraft_per_sitl, plan.vehicle_ids):
        cmd = sitl_command(scenario, vids, sections.agent, sections.sitl, speedup=plan.speedup, epoch_unix_s=epoch,
                           observer_endpoint=None, zenoh_file=str(truth_file), tlog=str(logs / "sitl-{sysid}.tlog"),
                           signing_key_store=str(mavlink_keys / SITL_KEY_STORE) if mavlink_keys else None,
                           python=sys.executable)
        child = supervisor.spawn(sitl_name(vids), cmd)
        ready = launch.read_ready_lines(child.lines, child.proc, len(vids))
        if len(ready) < len(vids):
            raise ProcessFailed(f"node {plan.index}: {child.name} did not report ready:\n{child.tail()}")
        endpoints.update({sysid: "tcp:" + url.split(":", 1)[1] for sysid, url in ready.items()})
    keys = base / "keys" if plan.authenticated else None
    k = plan.agents_per_process
    for group in agent_groups(plan.vehicle_ids, k):
        name = agents_session_name(group, k)
        zenoh_file = logs / (f"zenoh-{group[0]}.toml" if len(group) == 1 else f"zenoh-{name}.toml")
        write_zenoh_settings(zenoh_file, client)
        config = base / SCENARIO_FILE
        if k == 1:
            cmd = agent_command(sys.executable, config, group[0], endpoints[group[0]], zenoh_file, epoch, logs, keys,
                                mavlink_keys)
        else:
            cmd = agent_host_command(sys.executable, config, {vid: endpoints[vid] for vid in group}, zenoh_file,
                                     epoch, logs, keys, mavlink_keys)
        supervisor.spawn(agent_process_name(group, k), cmd + list(plan.agent_args))
    return endpoints


def _watch(supervisor: Supervisor, channels: Channels, plan: NodePlan) -> bool:
    """Report exits until the launcher says stop (True) or falls silent (False)."""
    stop, reports, heartbeat = channels.stop, channels.reports, channels.heartbeat
    last_beat, beat_at = None, time.monotonic()
    while not stop.wait(timeout=POLL_S):
        for child, report in supervisor.exits():
            reports.put({"node": plan.index, "kind": "exit", "name": child.name, "report": report})
        beat = heartbeat.get(timeout=plan.launcher_silence_s)
        now = time.monotonic()
        if beat != last_beat:
            last_beat, beat_at = beat, now
        elif now - beat_at > plan.launcher_silence_s:
            print(f"node {plan.index}: no heartbeat from the launcher for {plan.launcher_silence_s:g} s: "
                  "stopping this node's aircraft", file=sys.stderr, flush=True)
            return False
    return True
