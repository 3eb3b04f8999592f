"""Several agents in one process, in simulation (``swarm-sim run --agents-per-process K``).

    python -m sim_bridge.agents.agent_host --config C --agent VID=MAVLINK_URL [--agent ...] --zenoh FILE \\
        [--peer-keys DIR --peer-roster R] [--mavlink-keys DIR] [--mission-start T] [--stats-dir D] [--loss P ...]

Each agent keeps everything the one-agent daemon has: its MAVLink link to its own SITL endpoint,
its MAVLink signing key, its neighbour table, its peer link (publisher, subscribers, liveliness
token, inbox, counters, signing key), its simulated radio, its failsafes and reconnections, its statistics file
(``DIR/agent-<id>.json``) and its log lines (``vehicle <id>: ...``). What they share is the
process: one Zenoh session, opened here, through which they hear each other as they hear any
other agent (``PeerLink(session=...)``); one subscription to the swarm's states, each received
and decoded once and put in the inbox of every agent that would have subscribed to it
(``SharedIntake``); the outcomes of signature checks (``CheckedSignatures``: each agent still
admits each state by its own cells, roster, window and replay rules); and one thread, which
waits on every MAVLink socket at once, drains the intake, and runs an agent's tick when its
telemetry arrives, and every agent's failsafes at least every ``FAILSAFE_PERIOD_S``, as the
daemon's own loop does; the agents whose telemetry came in one wake-up run the controller as
one batch of rows through the compiled laws (``compiled_control.compiled_control_rows``).

The agent flying beside a real autopilot stays one process per aircraft (``swarm-agent``).
"""

from __future__ import annotations

import argparse
import logging
import selectors
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from sim_bridge.agents.sim_agent import outage, radio_for
from sim_bridge.batch import compiled_control
from sim_bridge.radio import add_radio_overrides
from swarm_agent.config.errors import ConfigError
from swarm_agent.daemon import (
    AgentPlan,
    AgentProcess,
    FlyingAgent,
    Reconnection,
    add_swarm_arguments,
    agent_settings,
    check_agents,
    fly_agents,
    security_settings,
    stop_on_signals,
    use_log_level,
)
from swarm_agent.exit_codes import failed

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
    p.add_argument("--mavlink-keys", help="directory of the agents' MAVLink 2 signing keys (mavlink-<id>.key, "
                                          "mode 0600); overrides [agent] signing_key_file")
    add_swarm_arguments(p)
    p.add_argument("--stats-dir", help="write each agent's loop statistics here on exit (agent-<id>.json)")
    p.add_argument("--log-level", default="INFO")
    add_radio_overrides(p)
    p.add_argument("--radio-outage", action="append", default=[], type=outage, metavar="VID:START+DURATION",
                   help="as sim_bridge.agents.sim_agent's")
    return p


@dataclass
class Slot:
    """One agent of the process and what its loop needs beside it."""

    flying: FlyingAgent
    reconnection: Reconnection
    last_tick_s: float = -float("inf")
    socket: object = field(default=None, repr=False)  # the link's socket as registered


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    use_log_level(args.log_level)
    from sim_bridge.swarm.mavlink_keys import key_path
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.config.signing_key import read_key_file
    from swarm_agent.config.zenoh_settings import load_zenoh_settings
    from swarm_agent.security.peer_auth import CheckedSignatures, peer_auth_for

    ids = [vid for vid, _ in args.agent]
    try:
        if len(set(ids)) != len(ids):
            raise ConfigError([f"--agent: each vehicle once, got {ids}"])
        scenario = load_scenario(args.config, args.set)
        settings, key = agent_settings(scenario, args.mission_start, None)
        keys = ({vid: read_key_file(key_path(Path(args.mavlink_keys), vid), "--mavlink-keys") for vid in ids}
                if args.mavlink_keys else dict.fromkeys(ids, key))
        check_agents(scenario, settings, ids)
        zenoh_settings = load_zenoh_settings(args.zenoh)
        security = security_settings(scenario)
        checked = CheckedSignatures()  # each peer state's signature checked once for the process's agents
        auth = {vid: peer_auth_for(security, settings.swarm_id, vid,
                                   str(Path(args.peer_keys) / f"vehicle-{vid}.key") if args.peer_keys else None,
                                   args.peer_roster, checked) for vid in ids}
    except (ConfigError, KeyError, OSError) as exc:
        return failed(exc)

    stop = stop_on_signals()
    if security.peer_auth == "off":
        log.warning("vehicles %s: security.peer_auth is off: peer states are neither signed nor checked", ids)
    stats_dir = Path(args.stats_dir) if args.stats_dir else None
    plans = tuple(AgentPlan(vid, url, vid, *auth[vid], stats_dir / f"agent-{vid}.json" if stats_dir else None,
                            keys[vid]) for vid, url in args.agent)
    steps = compiled_control.LoadingController(scenario.gains(), scenario.geometry)
    steps.start()  # while the agents connect and start: loading takes the GIL for a second or so
    process = AgentProcess(scenario, settings, plans, zenoh_settings, f"vehicles {ids}", shared_session=True,
                           controller=steps)
    return fly_agents(process, stop, lambda agents, stop: fly(agents, stop, steps),
                      lambda vid: radio_for(scenario, vid, args), log)


def fly(agents: list[FlyingAgent], stop: threading.Event, steps: compiled_control.LoadingController) -> None:
    """Every agent's loop in this thread: an agent ticks when its link has something to read, and
    at least every FAILSAFE_PERIOD_S; a lost link is retried as the daemon retries it. ``steps``,
    the agents' controller, has been loading its compiled laws since the process started."""
    slots = [Slot(agent, Reconnection(agent.agent)) for agent in agents]
    intake = agents[0].peers.intake if agents else None  # the process's peer states, received once
    selector = selectors.DefaultSelector()
    try:
        _follow_sockets(selector, slots)
        while not stop.is_set():
            if selector.get_map():
                readable = {key.data for key, _ in selector.select(timeout=FAILSAFE_PERIOD_S)}
            else:  # no link at all (every autopilot gone): keep the failsafes' pace
                stop.wait(FAILSAFE_PERIOD_S)
                readable = set()
            if intake is not None:
                intake.drain()
            if readable:  # what came while the first woke us: the aircraft of a SITL send back to back
                readable |= {key.data for key, _ in selector.select(timeout=0.0)}
            _follow_sockets(selector, _turn(slots, readable, steps))
    finally:
        selector.close()
        if steps.batches:
            log.info("the agents' %d controller rows ran in %d calls", steps.batched_rows, steps.batches)


def _turn(slots: list[Slot], readable: set[int], steps: compiled_control.LoadingController) -> list[Slot]:
    """One loop turn of each agent whose link has something to read or whose failsafes are due:
    each reads and begins its tick (``Agent.prepare``), the controller runs once for the rows of
    all that command (``LoadingController.rows``), each sends its setpoint, then each ends its
    tick (``Agent.conclude``: its loiter point, its state, its failsafes). The slots that turned:
    only theirs may have a new socket (a lost link closed, a reconnection)."""
    now = time.monotonic()
    turning = [slot for slot in slots if id(slot) in readable or now - slot.last_tick_s >= FAILSAFE_PERIOD_S]
    ticks = []
    for slot in turning:
        slot.last_tick_s = now
        ticks.append(slot.flying.agent.prepare(timeout_s=0.0))
    commanding = [k for k, tick in enumerate(ticks) if tick is not None and tick.row is not None]
    outputs: list = [None] * len(ticks)
    if commanding:  # every setpoint out before any state is shared
        for k, out in zip(commanding, steps.rows([ticks[k].row for k in commanding])):
            outputs[k] = out
            turning[k].flying.agent.send_setpoint(ticks[k], out)
    for slot, tick, out in zip(turning, ticks, outputs):
        slot.flying.agent.conclude(tick, out)
        slot.reconnection.after_tick(time.monotonic())
    return turning


def _follow_sockets(selector: selectors.BaseSelector, slots: list[Slot]) -> None:
    """Keep the selector on the current socket of each of ``slots``' links: a reconnection
    replaces it. Every replaced socket leaves before any new one enters, since a new one may
    reuse the number of another agent's old one."""
    changed = [(slot, current) for slot in slots if (current := slot.flying.autopilot.selectable()) is not slot.socket]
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
