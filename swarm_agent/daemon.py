"""An agent process, from its command line to its exit status: the start-up, the loop and the
shutdown that ``swarm-agent`` (``swarm_agent/cli.py``) and the simulation's agents
(``sim_bridge/agents/``) share.

* ``add_agent_arguments``: swarm-agent's options, which the simulated agent takes too (and
  ``add_swarm_arguments``, those the agent host takes as well).
* ``serve``: one aircraft's agent from those options until signalled (``swarm-agent``).
* ``agent_settings``, ``check_agents``, ``security_settings``: the configuration every agent
  process checks before it connects anything.
* ``fly_agents``: what every agent process does with its checked configuration (``AgentProcess``),
  one agent or several (``sim_bridge/agents/agent_host.py``): for each agent, open its peer link
  and its autopilot and build its ``Agent`` (``open_agent``); start them all (``start_agents``:
  heap frozen, real-time priority); fly until signalled, the process's free heap memory given
  back every few seconds (``HeapTrimmer``); on the way out write each agent's statistics and
  close its links.
* ``run``: the one-agent loop, with ``Reconnection`` after a lost link.

Exit status (``swarm_agent/exit_codes.py``): 0, 2 when the configuration is refused, 4 when the
autopilot refuses a start-up command or never answers (docs/mavlink.md).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from swarm_agent.config.errors import ConfigError
from swarm_agent.exit_codes import EXIT_AUTOPILOT, EXIT_OK, failed
from swarm_agent.heap_trim import HeapTrimmer

if TYPE_CHECKING:
    from swarm_agent.agent import Agent
    from swarm_agent.autopilots.base import Autopilot
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import Scenario
    from swarm_agent.config.zenoh_settings import ZenohSettings
    from swarm_agent.peer_filter import PeerFilter
    from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier
    from swarm_agent.transport.peers import PeerLink

log = logging.getLogger("swarm_agent")
LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"
DEFAULT_ZENOH_BASE_PORT = 17447  # vehicle i listens on base + i in the default loopback mesh
STARTUP_WAIT_S = 30.0  # wall seconds for the autopilot to listen at start-up


def default_mavlink_url(vehicle_id: int) -> str:
    """ArduPilot's SITL convention: instance I = vehicle id - 1 serves TCP 5760 + 10 I."""
    return f"tcp:127.0.0.1:{5760 + 10 * (vehicle_id - 1)}"


def default_zenoh(scenario, vehicle_id: int):
    """Peer mode on loopback: listen on base + id, connect to every other vehicle of the scenario."""
    from swarm_agent.config.zenoh_settings import ZenohSettings

    return ZenohSettings(
        mode="peer",
        listen=[f"tcp/127.0.0.1:{DEFAULT_ZENOH_BASE_PORT + vehicle_id}"],
        connect=[f"tcp/127.0.0.1:{DEFAULT_ZENOH_BASE_PORT + v.id}" for v in scenario.vehicles if v.id != vehicle_id],
    )


def add_agent_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """swarm-agent's options (``serve`` takes what they parse to)."""
    p.add_argument("--config", required=True, help="scenario TOML (with an optional [agent] section)")
    p.add_argument("--vehicle", type=int, required=True, help="this aircraft's id in the scenario")
    p.add_argument("--mavlink", help="pymavlink URL of the autopilot (default tcp:127.0.0.1:5760+10*(id-1))")
    p.add_argument("--sysid", type=int, help="autopilot system id (default: the vehicle id)")
    p.add_argument("--signing-key-file", help="this aircraft's MAVLink 2 signing key (32 bytes or 64 hex digits, "
                                              "mode 0600); overrides [agent] signing_key_file")
    p.add_argument("--zenoh", help="Zenoh settings file (default: loopback peer mesh of the scenario)")
    p.add_argument("--peer-key", help="this vehicle's secret peer-state key (vehicle-<id>.key, mode 600)")
    add_swarm_arguments(p)
    p.add_argument("--stats", help="write loop statistics (JSON) here on exit")
    p.add_argument("--log-level", default="INFO")
    return p


def add_swarm_arguments(p: argparse.ArgumentParser) -> None:
    """The options of every agent process, one agent or several (``sim_bridge/agents/agent_host.py``):
    the swarm's roster, the scenario's overrides, the mission start."""
    p.add_argument("--peer-roster", help="the swarm's public peer-state keys (roster.toml), re-read when it changes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario value")
    p.add_argument("--mission-start", type=float, help="swarm time (s) of the trajectories' t = 0")


def use_log_level(level: str) -> None:
    """The process's log lines, at ``level`` and above: time, logger, level, message."""
    logging.basicConfig(level=level.upper(), format=LOG_FORMAT)


def serve(args: argparse.Namespace, peer_filter_factory=None) -> int:
    """One aircraft's agent, from ``add_agent_arguments``' options, until signalled: its exit
    status. ``peer_filter_factory(scenario, vehicle_id, args)`` builds the simulated radio in
    SITL runs."""
    use_log_level(args.log_level)
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.config.zenoh_settings import load_zenoh_settings
    from swarm_agent.security.peer_auth import peer_auth_for

    try:
        scenario = load_scenario(args.config, args.set)
        scenario.vehicle(args.vehicle)
        settings, key = agent_settings(scenario, args.mission_start, args.signing_key_file)
        check_agents(scenario, settings, [args.vehicle])  # refuse before connecting anything
        sysid = args.sysid or args.vehicle
        if not 1 <= sysid <= 255:
            raise ConfigError([f"--sysid: a MAVLink system id is 1..255, got {sysid} (give --sysid)"])
        zenoh_settings = load_zenoh_settings(args.zenoh) if args.zenoh else default_zenoh(scenario, args.vehicle)
        signer, verifier = peer_auth_for(security_settings(scenario), settings.swarm_id, args.vehicle,
                                         args.peer_key, args.peer_roster)
    except (ConfigError, KeyError, OSError) as exc:
        return failed(exc)

    stop = stop_on_signals()
    if signer is None:
        log.warning("vehicle %d: security.peer_auth is off: peer states are neither signed nor checked, and any "
                    "session that reaches the swarm's Zenoh network can steer this aircraft", args.vehicle)
    plan = AgentPlan(args.vehicle, args.mavlink or default_mavlink_url(args.vehicle), sysid, signer, verifier,
                     Path(args.stats) if args.stats else None, key)
    process = AgentProcess(scenario, settings, (plan,), zenoh_settings, f"vehicle {args.vehicle}")
    peer_filter = (lambda vid: peer_filter_factory(scenario, vid, args)) if peer_filter_factory else None
    return fly_agents(process, stop, lambda agents, stop: run(agents[0].agent, stop), peer_filter)


# --- the configuration, checked before anything is connected ------------------------------


def agent_settings(scenario, mission_start_s: float | None, signing_key_file: str | None):
    """The scenario's ``[agent]`` table with the command line's overrides, and the MAVLink
    signing key it names (None: unsigned). ConfigError or OSError when either is wrong."""
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.signing_key import read_key_file

    raw = dict(scenario.sections.get("agent", {}))
    if mission_start_s is not None:
        raw["mission_start_s"] = mission_start_s
    key_where = "agent.signing_key_file"
    if signing_key_file is not None:
        raw["signing_key_file"], key_where = signing_key_file, "--signing-key-file"
    settings = AgentSettings.from_dict(raw)
    return settings, (read_key_file(settings.signing_key_file, key_where) if settings.signing_key_file else None)


def check_agents(scenario, settings, vehicle_ids) -> None:
    """What the agents of ``vehicle_ids`` refuse to start with: a turn rate their bank limit
    cannot reach (KeyError for a vehicle not in the scenario), area cells that cut what the
    radio hears (ConfigError)."""
    from swarm_agent.agent import check_peer_area_cells, check_turn_rate_reachable

    for vid in vehicle_ids:
        check_turn_rate_reachable(scenario, vid, settings)
    check_peer_area_cells(scenario, settings)


def security_settings(scenario):
    """The scenario's ``[security]`` table (``SecuritySettings``)."""
    from swarm_agent.config.security_settings import SecuritySettings

    return SecuritySettings.from_dict(dict(scenario.sections.get("security", {})))


def stop_on_signals() -> threading.Event:
    """An event that SIGINT and SIGTERM set: the process's loop ends when it is set."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


# --- the agents of a process: built, started, flown, closed -------------------------------


@dataclass(frozen=True)
class AgentPlan:
    """One agent of a process as its configuration was checked: its vehicle, its autopilot's
    URL and system id, its peer-state signer and verifier (None with peer_auth off), where
    its statistics go on exit (None: nowhere) and its MAVLink signing key (None: unsigned)."""

    vehicle_id: int
    mavlink_url: str
    system_id: int
    signer: PeerSigner | None = None
    verifier: PeerVerifier | None = None
    stats_path: Path | None = None
    signing_key: bytes | None = None


@dataclass(frozen=True)
class AgentProcess:
    """What one agent process flies: the scenario, the ``[agent]`` settings its agents share,
    its agents, its Zenoh settings (with ``shared_session`` one session
    for all its agents, else one each) and the name its log lines give it (``vehicle 3``)."""

    scenario: Scenario
    settings: AgentSettings
    agents: tuple[AgentPlan, ...]
    zenoh: ZenohSettings
    name: str
    shared_session: bool = False
    controller: Callable | None = None  # what the agents run in place of control_step (None: it)


@dataclass
class FlyingAgent:
    """One agent of the process as built: its autopilot and its peer link, and its ``Agent``
    once both are open."""

    plan: AgentPlan
    autopilot: Autopilot
    peers: PeerLink
    agent: Agent | None = None

    @property
    def vehicle_id(self) -> int:
        return self.plan.vehicle_id

    def close(self) -> None:
        """Its statistics written, if it got as far as an Agent; its links closed."""
        if self.agent is not None and self.plan.stats_path is not None:
            self.plan.stats_path.write_text(json.dumps(self.agent.stats(), indent=2, default=str))
        self.peers.close()
        self.autopilot.close()


def fly_agents(process: AgentProcess, stop: threading.Event, fly: Callable[[list[FlyingAgent], threading.Event], None],
               peer_filter_for: Callable[[int], PeerFilter | None] | None = None,
               logger: logging.Logger = log) -> int:
    """Every agent of ``process`` opened (``open_agent``) and started together (``start_agents``),
    then ``fly(agents, stop)``; whatever happens, each agent's statistics written and its links
    closed. ``peer_filter_for(vehicle_id)``: what stands between that agent's peer subscription
    and its neighbour table (None: nothing). The exit status: 0, 2 (ConfigError), 4
    (AutopilotError), the error printed."""
    from swarm_agent.autopilots.base import AutopilotError
    from swarm_agent.transport.peers import PeerLink, SharedIntake, open_session

    settings = process.settings
    session = intake = None
    agents: list[FlyingAgent] = []
    trimmer = HeapTrimmer()  # what a stall's backlog left in the allocator, given back while flying
    try:
        if process.shared_session:
            session = open_session(process.zenoh)
            intake = SharedIntake(session, settings.swarm_id, bool(settings.peer_area_cell_m)).open()
        for plan in process.agents:
            agent = FlyingAgent(plan, build_autopilot(process.scenario, settings, plan.mavlink_url, plan.system_id,
                                                      plan.signing_key),
                                PeerLink(None if session else process.zenoh, settings.swarm_id, plan.vehicle_id,
                                         area_cell_m=settings.peer_area_cell_m, signer=plan.signer,
                                         verifier=plan.verifier, session=session, intake=intake))
            agents.append(agent)
            open_agent(process.scenario, settings, agent, peer_filter_for, stop, process.controller)
        start_agents([a.agent for a in agents], settings.realtime_priority)
        logger.info("%s: running", process.name)
        trimmer.start()
        fly(agents, stop)
    except ConfigError as exc:
        return failed(exc)
    except AutopilotError as exc:
        return failed(exc, EXIT_AUTOPILOT)
    finally:
        trimmer.stop()
        for agent in agents:
            agent.close()
        if intake is not None:
            intake.close()
        if session is not None:
            session.close()
    return EXIT_OK


def open_agent(scenario: Scenario, settings: AgentSettings, agent: FlyingAgent,
               peer_filter_for: Callable[[int], PeerFilter | None] | None, stop: threading.Event,
               controller: Callable | None = None) -> None:
    """``agent``'s peer link opened, its autopilot connected (``open_autopilot``), its ``Agent``
    built on them (not started), running ``controller`` where given."""
    from swarm_agent.agent import Agent

    agent.peers.open()
    open_autopilot(agent.autopilot, stop)
    peer_filter = peer_filter_for(agent.vehicle_id) if peer_filter_for else None
    agent.agent = Agent(scenario, agent.vehicle_id, settings, agent.autopilot, agent.peers, peer_filter,
                        controller=controller)


def start_agents(agents, priority: int) -> None:
    """The heap frozen, the agents started (several together, as as many daemons would: none
    waits on another's heartbeat or parameters), the loop at real-time ``priority``."""
    freeze_heap()
    if len(agents) == 1:
        agents[0].start()
    else:
        with ThreadPoolExecutor(max_workers=len(agents)) as pool:
            for started in [pool.submit(agent.start) for agent in agents]:
                started.result()
    use_priority(agents, priority)


def build_autopilot(scenario, settings, url: str, system_id: int, signing_key: bytes | None):
    """The aircraft's autopilot (ArduPlane) at ``url``, not yet connected."""
    from swarm_agent.autopilots.arduplane import ArduPlane
    from swarm_agent.transport.mavlink_link import AutopilotSettings

    return ArduPlane(
        AutopilotSettings(
            url=url, system_id=system_id, telemetry_rate_hz=settings.control_rate_hz,
            heartbeat_timeout_s=settings.heartbeat_timeout_s, signing_key=signing_key,
        ),
        scenario.origin,
    )


def freeze_heap() -> None:
    """Everything built so far (modules, configuration) lives for the whole flight: keep it out
    of the collector's full passes, which otherwise stall a tick for milliseconds. Called before
    the agents start: the collection itself takes tens of ms, while no telemetry flows yet."""
    gc.collect()
    gc.freeze()


def use_priority(agents, priority: int) -> None:
    """The process's control loop at SCHED_FIFO ``priority`` (0: normal), counted per agent if refused."""
    from swarm_agent.timing import use_realtime_priority

    if not priority:
        return
    ids = ", ".join(str(a.vehicle_id) for a in agents)
    if use_realtime_priority(priority):
        log.info("vehicle %s: control loop at SCHED_FIFO priority %d", ids, priority)
        return
    for agent in agents:
        agent.counters["realtime_priority_refused"] += 1
    log.warning("vehicle %s: SCHED_FIFO priority %d refused (needs CAP_SYS_NICE); running at normal priority",
                ids, priority)


def open_autopilot(autopilot, stop: threading.Event) -> None:
    """Connect at start-up, trying every half second for up to STARTUP_WAIT_S (an autopilot
    started with us may not listen yet) unless asked to stop."""
    from swarm_agent.autopilots.base import AutopilotError

    deadline = time.monotonic() + STARTUP_WAIT_S
    while True:
        try:
            return autopilot.open()
        except AutopilotError:
            if stop.is_set() or time.monotonic() > deadline:
                raise
            stop.wait(0.5)


# --- the loop -----------------------------------------------------------------------------


class Reconnection:
    """When an agent whose link is lost tries a new connection: half a second after the loss,
    then backing off twice as long each time up to 5 s, until a heartbeat comes back."""

    def __init__(self, agent):
        self.agent = agent
        self._backoff_s = 0.5
        self._next_attempt_s: float | None = None

    def after_tick(self, now_s: float) -> None:
        from swarm_agent.agent import Phase
        from swarm_agent.autopilots.base import AutopilotError

        if self.agent.phase is not Phase.LINK_LOST:
            self._backoff_s, self._next_attempt_s = 0.5, None
            return
        if self._next_attempt_s is None:
            self._next_attempt_s = now_s + self._backoff_s
        elif now_s >= self._next_attempt_s:
            # a new connection; if no heartbeat comes back on it before the next attempt, the
            # one after waits twice as long (an autopilot heartbeats at 1 Hz)
            try:
                self.agent.reconnect()
            except AutopilotError as exc:  # nothing listens (TCP refused), or the connect timed out
                log.warning("vehicle %d: %s", self.agent.vehicle_id, exc)
            self._backoff_s = min(2 * self._backoff_s, 5.0)
            self._next_attempt_s = now_s + self._backoff_s


def run(agent, stop: threading.Event) -> None:
    """The loop, with reconnection after a lost link."""
    reconnection = Reconnection(agent)
    while not stop.is_set():
        agent.run_once()
        reconnection.after_tick(time.monotonic())
