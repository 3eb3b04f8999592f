"""Several agents in one process, in simulation (``swarm-sim run --agents-per-process K``).

    python -m sim_bridge.agents.agent_host --config C --agent VID=MAVLINK_URL [--agent ...] --zenoh FILE \\
        [--peer-keys DIR --peer-roster R] [--mission-start T] [--stats-dir D] [--loss P ...]

Each agent keeps everything the one-agent daemon has: its MAVLink link to its own SITL endpoint,
its neighbour table, its peer link (publisher, subscribers, liveliness token, inbox, counters,
signing key), its simulated radio, its failsafes and reconnections, its statistics file
(``DIR/agent-<id>.json``) and its log lines (``vehicle <id>: ...``). What they share is the
process: one Zenoh session, opened here, through which they hear each other as they hear any
other agent (``PeerLink(session=...)``); the outcomes of signature checks (``CheckedSignatures``:
each agent still admits each state by its own roster, window and replay rules); and one thread, which waits on every MAVLink socket at
once and runs an agent's tick when its telemetry arrives, and every agent's failsafes at least
every ``FAILSAFE_PERIOD_S``, as the daemon's own loop does.

The agent flying beside a real autopilot stays one process per aircraft (``swarm-agent``).
"""

from __future__ import annotations

import argparse
import json
import logging
import selectors
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from sim_bridge.agents.sim_agent import outage, radio_for
from sim_bridge.radio import add_radio_overrides
from swarm_agent.config.errors import ConfigError
from swarm_agent.exit_codes import EXIT_AUTOPILOT, EXIT_CONFIG, EXIT_OK

log = logging.getLogger("sim_bridge.agents.agent_host")

FAILSAFE_PERIOD_S = 0.05  # the daemon's run_once timeout: how late a failsafe timer may be noticed


def agent_endpoint(text: str) -> tuple[int, str]:
    vid, sep, url = text.partition("=")
    try:
        if not sep or not url:
            raise ValueError
        return int(vid), url
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected VID=MAVLINK_URL, e.g. 3=tcp:127.0.0.1:5780") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agent-host", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, help="scenario TOML")
    p.add_argument("--agent", action="append", required=True, type=agent_endpoint, metavar="VID=MAVLINK_URL",
                   help="one agent: its vehicle id (also its autopilot's system id) and its autopilot (repeatable)")
    p.add_argument("--zenoh", required=True, help="settings of the process's one Zenoh session")
    p.add_argument("--peer-keys", help="directory of the agents' secret peer-state keys (vehicle-<id>.key)")
    p.add_argument("--peer-roster", help="the swarm's public peer-state keys (roster.toml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario value")
    p.add_argument("--mission-start", type=float, help="swarm time (s) of the trajectories' t = 0")
    p.add_argument("--stats-dir", help="write each agent's loop statistics here on exit (agent-<id>.json)")
    p.add_argument("--log-level", default="INFO")
    add_radio_overrides(p)
    p.add_argument("--radio-outage", action="append", default=[], type=outage, metavar="VID:START+DURATION",
                   help="as sim_bridge.agents.sim_agent's")
    return p


@dataclass
class Slot:
    """One agent of the process and what its loop needs beside it."""

    vehicle_id: int
    autopilot: object
    peers: object
    agent: object = None
    reconnection: object = None
    last_tick_s: float = -float("inf")
    socket: object = field(default=None, repr=False)  # the link's socket as registered


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from swarm_agent.agent import Agent, check_peer_area_cells, check_turn_rate_reachable
    from swarm_agent.autopilots.base import AutopilotError
    from swarm_agent.cli import Reconnection, agent_settings, build_autopilot, freeze_heap, open_autopilot, use_priority
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.config.security_settings import SecuritySettings
    from swarm_agent.config.zenoh_settings import load_zenoh_settings
    from swarm_agent.security.peer_auth import CheckedSignatures, peer_auth_for
    from swarm_agent.transport.peers import PeerLink, open_session

    ids = [vid for vid, _ in args.agent]
    try:
        if len(set(ids)) != len(ids):
            raise ConfigError([f"--agent: each vehicle once, got {ids}"])
        scenario = load_scenario(args.config, args.set)
        settings, key = agent_settings(scenario, args.mission_start, None)
        for vid in ids:
            scenario.vehicle(vid)
            check_turn_rate_reachable(scenario, vid, settings)
        check_peer_area_cells(scenario, settings)
        zenoh_settings = load_zenoh_settings(args.zenoh)
        security = SecuritySettings.from_dict(dict(scenario.sections.get("security", {})))
        checked = CheckedSignatures()  # each peer state's signature checked once for the process's agents
        auth = {vid: peer_auth_for(security, settings.swarm_id, vid,
                                   str(Path(args.peer_keys) / f"vehicle-{vid}.key") if args.peer_keys else None,
                                   args.peer_roster, checked) for vid in ids}
    except (ConfigError, KeyError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONFIG

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if security.peer_auth == "off":
        log.warning("vehicles %s: security.peer_auth is off: peer states are neither signed nor checked", ids)

    session = None
    slots: list[Slot] = []
    code = EXIT_OK
    try:
        session = open_session(zenoh_settings)
        for vid, url in args.agent:
            signer, verifier = auth[vid]
            slot = Slot(vid, build_autopilot(scenario, settings, url, vid, key),
                        PeerLink(None, settings.swarm_id, vid, area_cell_m=settings.peer_area_cell_m,
                                 signer=signer, verifier=verifier, session=session))
            slots.append(slot)
            slot.peers.open()
            open_autopilot(slot.autopilot, stop)
            slot.agent = Agent(scenario, vid, settings, slot.autopilot, slot.peers, radio_for(scenario, vid, args))
            slot.reconnection = Reconnection(slot.agent)
        freeze_heap()
        # together, as K daemons would: none waits on another's heartbeat or parameters
        with ThreadPoolExecutor(max_workers=len(slots)) as pool:
            for started in [pool.submit(slot.agent.start) for slot in slots]:
                started.result()
        use_priority([slot.agent for slot in slots], settings.realtime_priority)
        log.info("vehicles %s: running", ids)
        fly(slots, stop)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except AutopilotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = EXIT_AUTOPILOT
    finally:
        for slot in slots:
            if slot.agent is not None and args.stats_dir:
                path = Path(args.stats_dir) / f"agent-{slot.vehicle_id}.json"
                path.write_text(json.dumps(slot.agent.stats(), indent=2, default=str))
            slot.peers.close()
            slot.autopilot.close()
        if session is not None:
            session.close()
    return code


def fly(slots: list[Slot], stop: threading.Event) -> None:
    """Every agent's loop in this thread: an agent ticks when its link has something to read, and
    at least every FAILSAFE_PERIOD_S; a lost link is retried as the daemon retries it."""
    selector = selectors.DefaultSelector()
    try:
        while not stop.is_set():
            _follow_sockets(selector, slots)
            if selector.get_map():
                readable = {key.data for key, _ in selector.select(timeout=FAILSAFE_PERIOD_S)}
            else:  # no link at all (every autopilot gone): keep the failsafes' pace
                stop.wait(FAILSAFE_PERIOD_S)
                readable = set()
            for slot in slots:
                now = time.monotonic()
                if id(slot) in readable or now - slot.last_tick_s >= FAILSAFE_PERIOD_S:
                    slot.last_tick_s = now
                    slot.agent.run_once(timeout_s=0.0)
                    slot.reconnection.after_tick(time.monotonic())
    finally:
        selector.close()


def _follow_sockets(selector: selectors.BaseSelector, slots: list[Slot]) -> None:
    """Keep the selector on each link's current socket: a reconnection replaces it. Every
    replaced socket leaves before any new one enters, since a new one may reuse the number of
    another agent's old one."""
    changed = [(slot, current) for slot in slots if (current := slot.autopilot.selectable()) is not slot.socket]
    for slot, _ in changed:
        if slot.socket is not None:
            try:
                selector.unregister(slot.socket)
            except (KeyError, ValueError):
                pass
    for slot, current in changed:
        slot.socket = current
        if current is not None:
            selector.register(current, selectors.EVENT_READ, id(slot))


if __name__ == "__main__":
    sys.exit(main())
