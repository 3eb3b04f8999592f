"""swarm-agent: fly one aircraft of a scenario beside its autopilot, until signalled."""

from __future__ import annotations

import argparse
import gc
import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path

from swarm_agent.config.errors import ConfigError
from swarm_agent.exit_codes import EXIT_AUTOPILOT, EXIT_CONFIG, EXIT_OK

log = logging.getLogger("swarm_agent")
DEFAULT_ZENOH_BASE_PORT = 17447  # vehicle i listens on base + i in the default loopback mesh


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-agent", description=__doc__,
                                epilog="swarm-agent setup-signing --help: give an aircraft its signing key")
    p.add_argument("--config", required=True, help="scenario TOML (with an optional [agent] section)")
    p.add_argument("--vehicle", type=int, required=True, help="this aircraft's id in the scenario")
    p.add_argument("--mavlink", help="pymavlink URL of the autopilot (default tcp:127.0.0.1:5760+10*(id-1))")
    p.add_argument("--sysid", type=int, help="autopilot system id (default: the vehicle id)")
    p.add_argument("--signing-key-file", help="this aircraft's MAVLink 2 signing key (32 bytes or 64 hex digits, "
                                              "mode 0600); overrides [agent] signing_key_file")
    p.add_argument("--zenoh", help="Zenoh settings file (default: loopback peer mesh of the scenario)")
    p.add_argument("--peer-key", help="this vehicle's secret peer-state key (vehicle-<id>.key, mode 600)")
    p.add_argument("--peer-roster", help="the swarm's public peer-state keys (roster.toml), re-read when it changes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario value")
    p.add_argument("--mission-start", type=float, help="swarm time (s) of the trajectories' t = 0")
    p.add_argument("--stats", help="write loop statistics (JSON) here on exit")
    p.add_argument("--log-level", default="INFO")
    return p


def main(argv: list[str] | None = None, peer_filter_factory=None, parser=None) -> int:
    """``peer_filter_factory(scenario, vehicle_id, args)`` builds the simulated radio in SITL runs."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["setup-signing"]:
        from swarm_agent.signing_setup import main as setup_signing

        return setup_signing(argv[1:])
    args = (parser or build_parser()).parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from swarm_agent.agent import Agent, check_peer_area_cells, check_turn_rate_reachable
    from swarm_agent.autopilots.base import AutopilotError
    from swarm_agent.transport.peers import PeerLink
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.config.zenoh_settings import load_zenoh_settings
    from swarm_agent.config.security_settings import SecuritySettings
    from swarm_agent.security.peer_auth import peer_auth_for

    try:
        scenario = load_scenario(args.config, args.set)
        scenario.vehicle(args.vehicle)
        settings, key = agent_settings(scenario, args.mission_start, args.signing_key_file)
        check_turn_rate_reachable(scenario, args.vehicle, settings)  # refuse before connecting anything
        check_peer_area_cells(scenario, settings)
        sysid = args.sysid or args.vehicle
        if not 1 <= sysid <= 255:
            raise ConfigError([f"--sysid: a MAVLink system id is 1..255, got {sysid} (give --sysid)"])
        zenoh_settings = load_zenoh_settings(args.zenoh) if args.zenoh else default_zenoh(scenario, args.vehicle)
        security = SecuritySettings.from_dict(dict(scenario.sections.get("security", {})))
        signer, verifier = peer_auth_for(security, settings.swarm_id, args.vehicle, args.peer_key, args.peer_roster)
    except (ConfigError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONFIG

    autopilot = build_autopilot(scenario, settings, args.mavlink or default_mavlink_url(args.vehicle), sysid, key)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    if signer is None:
        log.warning("vehicle %d: security.peer_auth is off: peer states are neither signed nor checked, and any "
                    "session that reaches the swarm's Zenoh network can steer this aircraft", args.vehicle)
    peers = PeerLink(zenoh_settings, settings.swarm_id, args.vehicle, area_cell_m=settings.peer_area_cell_m,
                     signer=signer, verifier=verifier)
    code = EXIT_OK
    agent = None
    try:
        peers.open()
        open_autopilot(autopilot, stop)
        peer_filter = peer_filter_factory(scenario, args.vehicle, args) if peer_filter_factory else None
        agent = Agent(scenario, args.vehicle, settings, autopilot, peers, peer_filter)
        freeze_heap()
        agent.start()
        use_priority([agent], settings.realtime_priority)
        log.info("vehicle %d: running", args.vehicle)
        run(agent, stop)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except AutopilotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = EXIT_AUTOPILOT
    finally:
        if agent is not None and args.stats:
            Path(args.stats).write_text(json.dumps(agent.stats(), indent=2, default=str))
        peers.close()
        autopilot.close()
    return code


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


STARTUP_WAIT_S = 30.0  # wall seconds for the autopilot to listen at start-up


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


if __name__ == "__main__":
    sys.exit(main())
