"""Multi-process swarm runs: SITL and agent processes for a scenario's aircraft, recorded and reported.

The launcher starts every process with ``subprocess`` (never a fork of a process holding a Zenoh
session), gives all SITLs one start epoch so that they share a simulated clock, meshes the
agents' Zenoh sessions on loopback and adds its own observer session, through which it records
the SITLs' ground truth and the agents' shared states. Readiness, failures and the end of the
run are all judged from what it observes, on simulated time.

Two autopilots can fly the aircraft (``[sitl] autopilot``, ``swarm-sim run --autopilot``): our
SITL, which starts each aircraft airborne at its initial state at the epoch, and the real
ArduPlane firmware (:mod:`sim_bridge.firmware.fleet`), one process per aircraft, which takes off
from its initial position; the epoch (the trajectories' t = 0) is then set once every aircraft
is in GUIDED in the air, and ground truth comes from the firmware's SIM_STATE.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sim_bridge.firmware.fleet import FirmwareFleet
from sim_bridge.output.progress import Progress
from sim_bridge.output.recording import RunRecord, RunRecorder
from sim_bridge.sitl import launch
from sim_bridge.sitl.adsb import write_traffic_file
from sim_bridge.swarm.agent_command import (agent_command, agent_groups, agent_host_command, agent_options,
                                      agent_process_name, agents_session_name)
from sim_bridge.swarm.attachment import write_attachment
from sim_bridge.swarm.faults import FaultInjector, clock_skews
from sim_bridge.swarm.mavlink_keys import SITL_KEY_STORE, generate_mavlink_keys, key_from_passphrase
from sim_bridge.swarm.observer import SwarmObserver
from sim_bridge.swarm.options import SwarmOptions, swarm_sections
from sim_bridge.swarm.processes import ROUTER_START_S, Child, ProcessFailed, Supervisor
from sim_bridge.swarm.sitl_command import sitl_command, sitl_groups, sitl_name, stream_phases
from swarm_agent.autopilots import arduplane
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.zenoh_settings import ZenohSettings, write_zenoh_settings
from swarm_agent.core.neighbours import GHOST_STATUS
from swarm_agent.messages import PeerStatus
from swarm_agent.security.keys import generate_keys
from swarm_agent.security.peer_auth import PeerVerifier
from swarm_agent.security.tls import READERS, TRUTH_WRITER, client_tls, generate_tls, vehicle_name
from swarm_agent.transport.zenoh_router import READY_LINE as ROUTER_READY

log = logging.getLogger(__name__)

# Ready this long (wall seconds) after the epoch is late: its aircraft flew uncommanded meanwhile.
# On time is within a poll (0.1 s) and an agent's first tick.
LATE_READY_S = 0.5


class NotReady(RuntimeError):
    """The swarm did not become ready in time; the message names what was missing."""


def local_endpoint(socket_dir: Path, name: str) -> str:
    """A Zenoh listen endpoint on a Unix-domain socket: unlike a TCP port chosen in advance, it
    cannot be taken by another session's outgoing connection before its owner binds it."""
    return f"unixsock-stream/{socket_dir / (name + '.sock')}"


class SwarmRun:
    """One multi-process run of a scenario (``swarm-sim run``; docs/architecture.md, "A swarm
    run"). Use as a context manager: leaving it stops every child process.

    Made, it has started nothing: ``[agent]``, ``[sitl]`` and ``[security]`` are validated
    (``swarm_sections``, the warnings kept in ``warnings``) and the duration fixed.

    **Start** (``start``), every process by ``subprocess`` (``Supervisor``, each one's output in
    ``logs/``), in this order:

    1. with ``[security] peer_auth`` on (or a ``tls/`` router) a key per aircraft made for the
       run, and for ``tls/`` the router's certificates, in a private temporary directory that
       also holds the local mesh's Unix-domain sockets; and (unless ``mavlink_signing`` is off) a
       MAVLink signing key per aircraft there too (``mavlink_keys``), which its SITL requires
       from the start and its agent signs with;
    2. with ``--zenoh-router``, ``swarm-router``, waited for until it listens;
    3. the observer's session (``SwarmObserver``: truth, states, liveliness; with peer_auth on
       it records only states that verify), listening for the local mesh (``_sessions``) or a
       client of the router;
    4. the autopilots: our SITL processes (``sitl_groups``: one per aircraft, or up to K of one
       speed with ``--aircraft-per-sitl``), all given one start epoch ``lead_s`` of wall time
       ahead and each waited for until it prints a ready line per aircraft
       (``sim_bridge/sitl/launch.py``); or the real firmware (``FirmwareFleet``), one process per
       aircraft brought up to GUIDED in the air and given its key by SETUP_SIGNING on SERIAL0
       (``FirmwareFleet.sign``), the epoch then ``lead_s`` after the last got there, its ground
       truth (SIM_STATE) fed to the observer;
    5. the agents, with the epoch as their mission start: one ``sim_bridge.agents.sim_agent`` per
       aircraft, or one ``sim_bridge.agents.agent_host`` per K (``--agents-per-process``);
    6. ``logs/view.json``, what a viewer needs to attach (``write_attachment``).

    **Readiness** (``wait_ready``, within ``ready_timeout_s`` of wall time): every aircraft has
    ground truth and is in GUIDED, every agent holds its liveliness token and shares states
    without NOT_COMMANDING; ``missing()`` names what is not yet so (``NotReady`` at the deadline),
    and a child that exits first ends the wait (``ProcessFailed``).

    **Flight** (``fly``): until the run's simulated time (``sim_time_s``: the earliest of the
    SITLs' latest truth) reaches the duration, injecting the faults at their times
    (``FaultInjector``). A SITL that dies ends the run (``ProcessFailed``); an agent that dies is
    reported and the run goes on, its aircraft loitering (``failures``).

    **Record** (``record``): the observer's truth and the commanding agents' auxiliaries
    resampled on one simulated-time grid (``RunRecord``, docs/run-output.md).

    **Stop** (``stop``): what a fault froze thawed; then the agents, the firmware
    (``FirmwareFleet.stop``), our SITLs and the router, in that order, so that no SITL loiters
    under a live agent: each group SIGTERMed and SIGKILLed after 10 s (``Supervisor.stop``);
    then the observer closed and the private directory removed.

    ``ClusterRun`` (``sim_bridge/cluster/run.py``) is a SwarmRun whose processes are a Dask
    cluster's nodes' (docs/cluster.md).
    """

    def __init__(self, config_path: Path, scenario: Scenario, options: SwarmOptions, overrides=()):
        self.config_path = Path(config_path)
        self.scenario = scenario
        self.options = options
        self.overrides = list(overrides)
        sections = swarm_sections(scenario)  # here, not in every agent's log
        self.agent_settings, self.sitl_settings, self.security = sections.agent, sections.sitl, sections.security
        self.warnings = sections.warnings
        self.swarm_id = self.agent_settings.swarm_id
        self.duration_s = options.duration_s if options.duration_s is not None else scenario.duration_s
        self.out = Path(options.out_dir)
        self.out_logs = self.out / "logs"
        self.processes = Supervisor(self.out_logs)
        self.autopilot = options.autopilot or self.sitl_settings.autopilot
        self.observer: SwarmObserver | None = None
        self.fleet: FirmwareFleet | None = None
        self._autopilot_urls: dict[int, str] = {}  # the agents' links, by vehicle id
        self.epoch_unix_s: float | None = None  # swarm time (UTC) of simulated time 0
        self.wall_time_s = 0.0
        self._wall_at_epoch: float | None = None
        self.ready_late_s: float | None = None  # wall seconds past the epoch the swarm was ready (wait_ready)
        self._socket_dir: Path | None = None
        self._keys_dir: Path | None = None  # this run's peer-state keys, in the private directory
        self._mavlink_keys_dir: Path | None = None  # this run's MAVLink signing keys, there too
        self._passphrases: dict[int, str] = {}  # vehicle id -> its MAVLink key's passphrase
        self._router: Child | None = None
        self._router_cmd: list[str] = []
        self._sitl_of: dict[int, Child] = {}  # vehicle id -> the SITL process flying it
        self._agent_of: dict[int, Child] = {}  # vehicle id -> its agent's process (one agent per process)
        self.injector = FaultInjector(list(options.faults), self) if options.faults else None

    @property
    def children(self) -> list[Child]:
        return self.processes.children

    @property
    def failures(self) -> dict[str, str]:
        """Child name -> report, for every child that exited other than by an injected fault."""
        expected = self.injector.expected_exits if self.injector else set()
        return {name: report for name, report in self.processes.failures.items() if name not in expected}

    def child(self, name: str) -> Child:
        return self.processes.child(name)

    def process_count(self) -> int:
        """The run's processes: its children and the firmware's."""
        return len(self.children) + len(self.fleet.aircraft if self.fleet else ())

    # --- start -------------------------------------------------------------------------

    def __enter__(self) -> "SwarmRun":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        self.out_logs.mkdir(parents=True, exist_ok=True)
        if self.options.agents_per_process > 1:
            self._fill_controller_cache()
        # sun_path holds 107 bytes: the sockets live in a short private directory, not under --out
        self._socket_dir = Path(tempfile.mkdtemp(prefix="swarm-zenoh-"))
        ids = [v.id for v in self.scenario.vehicles]
        router = self.options.zenoh_router
        tls = router is not None and router.startswith("tls/")
        roster = None
        if self.security.authenticated or tls:  # a fresh key per aircraft for every run
            self._keys_dir = self._socket_dir / "keys"
            roster = generate_keys(ids, self._keys_dir)
        self._make_mavlink_keys(ids)
        if tls:
            host = router.split("/", 1)[1].rsplit(":", 1)[0].strip("[]")
            generate_tls(self._keys_dir, [*(vehicle_name(i) for i in ids), *READERS, TRUTH_WRITER],
                         sorted({host, "127.0.0.1", "localhost"}))
        verifier = None
        # Through a router others may attach, and only states signed by their vehicle are
        # recorded. The local mesh's sockets are in a private directory beside the keys: a
        # process that can reach them can read the keys too, and checking adds nothing there.
        if self.security.authenticated and router is not None:
            verifier = PeerVerifier(roster, self.swarm_id, self.security.window_s, self.security.max_verifications_per_peer)
        if router is not None:
            self._start_router(router, tls)
        sessions = self._sessions(router, tls)
        self.observer = SwarmObserver(sessions["observer"], self.swarm_id, verifier).open()
        if self.autopilot == "arduplane":
            endpoints = self._start_firmware()
        else:
            self.epoch_unix_s = self._wall_at_epoch = time.time() + self.options.lead_s
            truth_file = self.out_logs / "zenoh-sitl.toml"
            write_zenoh_settings(truth_file, sessions[TRUTH_WRITER])
            endpoints = {}
            groups = sitl_groups(self.scenario, self.options.aircraft_per_sitl)
            for group, phase in zip(groups, stream_phases(groups)):
                endpoints.update(self._start_sitl(group, truth_file, stream_phase=phase))
        for group in self.agent_groups:
            name = self._agents_session_name(group)
            zenoh_file = self.out_logs / (f"zenoh-{group[0]}.toml" if len(group) == 1 else f"zenoh-{name}.toml")
            write_zenoh_settings(zenoh_file, sessions[name])
            if self.options.agents_per_process == 1:
                self._start_agent(group[0], endpoints[group[0]], zenoh_file)
            else:
                self._start_agent_host(group, endpoints, zenoh_file)
        self._autopilot_urls = endpoints
        self._write_view_attachment(router, tls)

    def _fill_controller_cache(self) -> None:
        """The hosted agents' compiled controller loaded here once, before any process starts and
        the epoch is set: compiled into numba's cache if it was empty, so that every agent host
        only loads it (sim_bridge/batch/compiled_control.py)."""
        from sim_bridge.batch import compiled_control

        compiled_control.load(self.scenario.gains(), self.scenario.geometry)

    def _make_mavlink_keys(self, ids: list[int]) -> None:
        """Unless the run is unsigned, a MAVLink signing key per aircraft in the private directory."""
        if self.options.mavlink_signing:
            self._mavlink_keys_dir = self._socket_dir / "mavlink"
            self._passphrases = generate_mavlink_keys(ids, self._mavlink_keys_dir)

    def _write_view_attachment(self, router: str | None, tls: bool) -> None:
        """``logs/view.json``: what ``swarm-sim view --live`` needs to attach, as a client of
        the observer's session (which routes to its clients) or of the router."""
        if router is not None:
            settings = ZenohSettings(mode="client", connect=(router,),
                                     extra_json5=client_tls(self._keys_dir, "ground-station") if tls else {})
        else:
            settings = ZenohSettings(mode="client", connect=(local_endpoint(self._socket_dir, "observer"),))
        roster = self._keys_dir / "roster.toml" if self.security.authenticated else None
        write_attachment(self.out_logs, config=self.config_path, overrides=self.overrides, swarm_id=self.swarm_id,
                         settings=settings, roster=roster, epoch_unix_s=self.epoch_unix_s, duration_s=self.duration_s)

    @property
    def agent_groups(self) -> list[list[int]]:
        return agent_groups([v.id for v in self.scenario.vehicles], self.options.agents_per_process)

    def _agents_session_name(self, group: list[int]) -> str:
        return agents_session_name(group, self.options.agents_per_process)

    def _sessions(self, router: str | None, tls: bool) -> dict[str, ZenohSettings]:
        """Each session's settings by its name (``observer``, ``simulator``, ``vehicle-<id>`` or ``agents-...``):
        clients of the router, or a peer mesh on Unix-domain sockets around the observer."""
        agents = [self._agents_session_name(group) for group in self.agent_groups]
        names = ("observer", TRUTH_WRITER, *agents)
        if router is not None:
            return {name: ZenohSettings(mode="client", connect=(router,),
                                        extra_json5=client_tls(self._keys_dir, name) if tls else {}) for name in names}
        observer_endpoint = local_endpoint(self._socket_dir, "observer")
        agent_endpoints = {name: local_endpoint(self._socket_dir, name) for name in agents}
        sessions = {"observer": ZenohSettings(mode="peer", listen=(observer_endpoint,)),
                    TRUTH_WRITER: ZenohSettings(mode="peer", connect=(observer_endpoint,))}
        for name, listen in agent_endpoints.items():
            others = [e for other, e in agent_endpoints.items() if other != name]
            sessions[name] = ZenohSettings(mode="peer", listen=(listen,), connect=(observer_endpoint, *others))
        return sessions

    def _start_router(self, endpoint: str, tls: bool) -> None:
        """``swarm-router`` listening at ``endpoint`` (with the run's credentials over TLS)."""
        self._router_cmd = [self.options.python, "-m", "swarm_agent.router", "--listen", endpoint]
        if tls:
            self._router_cmd += ["--credentials", str(self._keys_dir), "--swarm", self.swarm_id]
        self._spawn_router("router")

    def restart_router(self) -> str:
        """Stop the router and start another on the same endpoint; the old one's name."""
        old = self._router
        os.killpg(old.proc.pid, signal.SIGTERM)
        try:
            old.proc.wait(10)
        except subprocess.TimeoutExpired:  # a router holds no state
            os.killpg(old.proc.pid, signal.SIGKILL)
            old.proc.wait(5)
        restarts = sum(c.name.startswith("router") for c in self.children)
        self._spawn_router(f"router-{restarts + 1}")
        return old.name

    def _spawn_router(self, name: str) -> None:
        child = self._router = self.processes.spawn(name, self._router_cmd)
        if not child.wait_line(ROUTER_READY, ROUTER_START_S):
            raise ProcessFailed(f"the router did not start listening on {self.options.zenoh_router}:\n{child.tail()}")

    def ground_station_passphrase(self, vid: int) -> str | None:
        """The passphrase of vehicle ``vid``'s MAVLink signing key, for a ground station
        (MAVProxy's ``signing key PASSPHRASE``); None when the run does not sign."""
        return self._passphrases.get(vid)

    @property
    def mavlink_signing(self) -> bool:
        return bool(self._passphrases)

    def ground_station_url(self, vid: int) -> str:
        """Where an operator's ground station connects to vehicle ``vid``'s autopilot: the
        firmware's SERIAL2, our SITL's one endpoint (it takes any number of clients)."""
        if self.fleet is not None:
            return self.fleet.aircraft[vid].operator_url
        return self._autopilot_urls[vid]

    def _traffic_file(self) -> str | None:
        """The scenario's intruders for the SITLs' ADS-B lists, written once; None without any."""
        if not self.scenario.intruders:
            return None
        path = self.out_logs / "traffic.json"
        if not path.exists():
            write_traffic_file(path, self.scenario.intruders)
        return str(path)

    def _start_sitl(self, vids: list[int], truth_file: Path, stream_phase: float) -> dict[int, str]:
        """One SITL process for ``vids`` (aircraft of one speed), its streams at ``stream_phase``
        of their periods: their MAVLink URLs by id."""
        cmd = sitl_command(self.scenario, vids, self.agent_settings, self.sitl_settings,
                           speedup=self.options.speedup, epoch_unix_s=self.epoch_unix_s,
                           observer_endpoint=None, zenoh_file=str(truth_file),
                           tlog=str(self.out_logs / "sitl-{sysid}.tlog"), traffic_file=self._traffic_file(),
                           signing_key_store=str(self._mavlink_keys_dir / SITL_KEY_STORE) if self._mavlink_keys_dir else None,
                           python=self.options.python, stream_phase=stream_phase,
                           extra=clock_skews(list(self.options.faults), vids))
        child = self.processes.spawn(sitl_name(vids), cmd)
        self._sitl_of.update(dict.fromkeys(vids, child))
        endpoints = launch.read_ready_lines(child.lines, child.proc, len(vids))
        if len(endpoints) < len(vids):
            raise ProcessFailed(f"{child.name} did not report ready:\n{child.tail()}")
        return {sysid: "tcp:" + url.split(":", 1)[1] for sysid, url in endpoints.items()}

    def _start_firmware(self) -> dict[int, str]:
        """One real ArduPlane per aircraft, brought up to GUIDED in the air: their companion links
        by id. The epoch is ``lead_s`` of wall time (at the speed-up) after the last reached GUIDED."""
        o = self.options
        if o.arduplane is None:
            raise ProcessFailed("autopilot 'arduplane' needs the firmware's path (--arduplane PATH)")
        self.fleet = FirmwareFleet(self.scenario, Path(o.arduplane), self.out_logs, speedup=o.speedup,
                                   start_time_unix_s=int(time.time()), altitude_m=self.agent_settings.altitude_m,
                                   loiter_radius_m=self.sitl_settings.loiter_radius_m,
                                   wind=(self.sitl_settings.wind_speed_m_s, self.sitl_settings.wind_from_deg,
                                         self.sitl_settings.wind_turbulence_m_s))
        self.fleet.start()
        if self._mavlink_keys_dir is not None:
            self.fleet.sign({vid: key_from_passphrase(p) for vid, p in self._passphrases.items()})
        self.epoch_unix_s = self.fleet.guided_swarm_time_s() + o.lead_s * o.speedup
        self._wall_at_epoch = time.time() + o.lead_s
        self.fleet.start_truth(self.observer.add_truth, self.epoch_unix_s, self.sitl_settings.truth_rate_hz)
        return {vid: a.companion_url for vid, a in self.fleet.aircraft.items()}

    def _start_agent(self, vid: int, mavlink_url: str, zenoh_file: Path, name: str | None = None) -> None:
        cmd = agent_command(self.options.python, self.config_path, vid, mavlink_url, zenoh_file,
                            self.epoch_unix_s, self.out_logs, self._keys_dir, self._mavlink_keys_dir)
        self._agent_of[vid] = self.processes.spawn(name or agent_process_name([vid], 1),
                                                   cmd + agent_options(self.options, self.overrides))

    def restart_agent(self, vid: int) -> str:
        """A new agent process for vehicle ``vid`` (its last one killed), as it was started, with
        its keys: it rejoins as an agent starting beside a flying aircraft does. Its name."""
        restarts = sum(c.name.startswith(f"agent-{vid}-restart-") for c in self.children)
        name = f"agent-{vid}-restart-{restarts + 1}"
        self._start_agent(vid, self._autopilot_urls[vid], self.out_logs / f"zenoh-{vid}.toml", name)
        return name

    def agent_child(self, vid: int) -> Child:
        """Vehicle ``vid``'s agent process now (one agent per process)."""
        return self._agent_of[vid]

    def _start_agent_host(self, vids: list[int], endpoints: dict[int, str], zenoh_file: Path) -> None:
        cmd = agent_host_command(self.options.python, self.config_path, {vid: endpoints[vid] for vid in vids},
                                 zenoh_file, self.epoch_unix_s, self.out_logs, self._keys_dir, self._mavlink_keys_dir)
        self.processes.spawn(agent_process_name(vids, len(vids)), cmd + agent_options(self.options, self.overrides))

    # --- run ---------------------------------------------------------------------------

    def check_children(self) -> None:
        """A dead SITL ends the run (its aircraft no longer exists); a dead agent is reported and
        the run goes on: its aircraft is still in the air, loitering, and the others must keep
        clear of it."""
        if self.fleet is not None and (exited := self.fleet.exited()):
            raise ProcessFailed("\n".join(exited))
        for child, report in self.processes.exits():
            if self.injector is not None and child.name in self.injector.expected_exits:
                log.warning("%s stopped by an injected fault", child.name)
                continue
            if child.name.startswith("sitl"):
                raise ProcessFailed(report)
            log.error("%s", report)
            print(f"error: {report}", file=sys.stderr)

    def sitl_child(self, vehicle_id: int) -> Child:
        return self._sitl_of[vehicle_id]

    def sitl_group(self, vehicle_id: int) -> set[int]:
        """The vehicles the SITL process flying ``vehicle_id`` flies."""
        child = self._sitl_of[vehicle_id]
        return {vid for vid, c in self._sitl_of.items() if c is child}

    def router_child(self) -> Child:
        return self._router

    def sim_time_s(self) -> float:
        """The run's simulated time: the earliest of the SITLs' latest truth samples (a SITL
        that a fault stopped or froze left out)."""
        absent = self.injector.absent_vehicles() if self.injector else set()
        latest = [self.observer.latest_truth(v.id) for v in self.scenario.vehicles if v.id not in absent]
        if any(t is None for t in latest):
            return -math.inf
        return min(t.sim_time_s for t in latest)

    def missing(self) -> list[str]:
        """What keeps the swarm from being ready, one item per aircraft and reason."""
        out = []
        alive = self.observer.alive()
        for v in self.scenario.vehicles:
            truth, state = self.observer.latest_truth(v.id), self.observer.latest_state(v.id)
            if truth is None:
                out.append(f"vehicle {v.id}: no ground truth from its SITL")
            elif truth.mode != arduplane.GUIDED:
                out.append(f"vehicle {v.id}: SITL in mode {truth.mode}, not GUIDED")
            if v.id not in alive:
                out.append(f"vehicle {v.id}: agent not seen on Zenoh (no liveliness token)")
            elif state is None or state.status & PeerStatus.NOT_COMMANDING:
                out.append(f"vehicle {v.id}: agent not commanding yet")
        return out

    def wait_ready(self) -> None:
        deadline = time.monotonic() + self.options.ready_timeout_s
        while True:
            self.check_children()
            if self.failures:
                raise ProcessFailed("before the swarm was ready: " + "\n".join(self.failures.values()))
            missing = self.missing()
            if not missing:
                self.ready_late_s = max(0.0, time.time() - self._wall_at_epoch)
                return
            if time.monotonic() > deadline:
                raise NotReady("swarm not ready after %g s:\n  %s" % (self.options.ready_timeout_s, "\n  ".join(missing)))
            time.sleep(0.1)

    def fly(self, until_s: float | None = None, on_tick: Callable[[float], None] | None = None) -> None:
        """Run until simulated time ``until_s`` (default: the run's duration); ``on_tick(sim_s)``
        every look (0.1 s of wall time) once simulated time has begun."""
        end = self.duration_s if until_s is None else min(until_s, self.duration_s)
        bar = Progress(self.duration_s, f"{self.scenario.name} swarm", "sim s") if self.options.progress else None
        try:
            while True:
                self.check_children()
                t = self.sim_time_s()
                if bar is not None:
                    bar.update_to(t)
                if self.injector is not None and t > -math.inf:
                    self.injector.tick(t)
                if on_tick is not None and t > -math.inf:
                    on_tick(t)
                if t >= end:
                    break
                time.sleep(0.1)
        finally:
            # the simulated span starts at the epoch (simulated time 0), not when this call did:
            # the swarm was already flying while the launcher waited for readiness
            self.wall_time_s = max(0.0, time.time() - self._wall_at_epoch)
            if bar is not None:
                bar.close()

    def commanding_since(self, sim_s: float, exclude=frozenset()) -> bool:
        """Every aircraft (but ``exclude``) shared a state newer than ``sim_s`` saying its agent commands."""
        stale = PeerStatus.NOT_COMMANDING | GHOST_STATUS
        for v in self.scenario.vehicles:
            if v.id in exclude:
                continue
            state = self.observer.latest_state(v.id)
            if state is None or state.time_s - self.epoch_unix_s < sim_s or state.status & stale:
                return False
        return True

    def stop(self) -> None:
        """Stop the agents, then the SITLs (so that no SITL loiters for a live agent)."""
        if self.injector is not None:
            self.injector.stop()  # thaw what is frozen: a stopped process ignores SIGTERM
        self.processes.stop(("agent",))
        if self.fleet is not None:
            self.fleet.stop()
        self.processes.stop(("sitl",))
        self.processes.stop(("router",))
        self._leave()

    def _leave(self) -> None:
        """Close the observer and remove the run's private directory (sockets, keys)."""
        if self.observer is not None:
            self.observer.close()
            self.observer = None
        if self._socket_dir is not None:
            shutil.rmtree(self._socket_dir, ignore_errors=True)
            self._socket_dir = None

    # --- record ------------------------------------------------------------------------

    def autopilot_description(self) -> dict:
        """Which autopilot flew, and its version."""
        if self.fleet is not None:
            return self.fleet.description()
        from importlib.metadata import version

        return {"name": "ours", "version": version("swarm-adapter")}

    def record(self, sample_rate_hz: float | None = None) -> RunRecord:
        """Ground truth (and the agents' auxiliaries) resampled on one simulated-time grid."""
        rate = sample_rate_hz or self.sitl_settings.truth_rate_hz
        gains = self.scenario.gains()
        latest = [self.observer.latest_truth(v.id) for v in self.scenario.vehicles]
        reached = max((t.sim_time_s for t in latest if t is not None), default=0.0)
        end = min(self.duration_s, reached)  # an interrupted run ends where it was stopped
        grid = np.arange(0.0, end + 1e-9, 1.0 / rate)
        recorder = RunRecorder(
            scenario=self.scenario.name, mode="swarm", step_s=1.0 / self.agent_settings.control_rate_hz,
            params=self.scenario.metrics_params(), ids=self.scenario.ids, r_b_m=gains.r_b_m,
            turn_rate_limit_rad_s=gains.turn_rate_limit_rad_s, n_samples=len(grid),
        )
        n = len(self.scenario.vehicles)
        pos = np.full((len(grid), n, 2), np.nan)
        heading = np.full((len(grid), n), np.nan)
        omega = np.full((len(grid), n), np.nan)
        aux = np.full((len(grid), n, 2), np.nan)
        for k, v in enumerate(self.scenario.vehicles):  # one aircraft's samples read at a time
            samples = self.observer.truth_records_of(v.id)
            if len(samples):
                t = samples["sim_time_s"]
                inside = (grid >= t[0]) & (grid <= t[-1])
                pos[inside, k, 0] = np.interp(grid[inside], t, samples["east_m"])
                pos[inside, k, 1] = np.interp(grid[inside], t, samples["north_m"])
                phi = np.unwrap(samples["phi_ccw_from_east_rad"].astype(float))
                heading[inside, k] = np.angle(np.exp(1j * np.interp(grid[inside], t, phi)))
                omega[inside, k] = -np.interp(grid[inside], t, samples["yaw_rate_rad_s"].astype(float))
            shared = [s for s in self.observer.states_of(v.id) if not s.status & PeerStatus.NOT_COMMANDING]
            if shared:
                t = np.array([s.time_s - self.epoch_unix_s for s in shared])
                order = np.argsort(t)
                t = t[order]
                inside = (grid >= t[0]) & (grid <= t[-1])
                for c in range(2):
                    values = np.array([s.aux_position_m[c] for s in shared])[order]
                    aux[inside, k, c] = np.interp(grid[inside], t, values)
        tracks = self.scenario.tracks()
        for j, t in enumerate(grid):
            desired, _ = tracks.evaluate(t)
            recorder.append(t, pos[j], heading[j], aux[j], desired, omega[j])
        return recorder.finish(
            wall_time_s=self.wall_time_s,
            extra={"speedup": self.options.speedup, "processes": self.process_count(),
                   "mavlink_signing": self.mavlink_signing,
                   "observer_dropped": dict(self.observer.dropped), "autopilot": self.autopilot_description()},
        )
