"""``swarm-sim view`` (a finished run replayed, or a running swarm attached to) and the viewer of
``swarm-sim run --view``."""

from __future__ import annotations

import argparse
import sys
import threading

from sim_bridge.view.frames import DEFAULT_RATE_HZ
from swarm_agent.exit_codes import EXIT_CONFIG, EXIT_OK


def add_server_arguments(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    parser.add_argument(f"--{prefix}host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    parser.add_argument(f"--{prefix}port", type=int, default=0, help="port to serve the page on (default 0: a free one)")
    parser.add_argument(f"--{prefix}rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                        help=f"frames a second pushed to the page (default {DEFAULT_RATE_HZ:g})")


def add_view_parser(sub) -> None:
    view = sub.add_parser("view", help="the swarm in a browser: a finished run replayed, or a running swarm live")
    view.add_argument("path", nargs="?", metavar="RUN_DIR",
                      help="replay: a batch or swarm run directory, a scenario TOML (a campaign's encounter, flown "
                           "now by the batch simulator) or a campaign directory with --encounter")
    view.add_argument("--encounter", metavar="NAME", help="with a campaign directory: encounters/NAME.toml")
    view.add_argument("--live", metavar="OUT_DIR", help="attach to the swarm run writing into OUT_DIR (its logs/view.json)")
    view.add_argument("--scenario", help="attach explicitly: the running swarm's scenario")
    view.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="with --scenario: its overrides")
    view.add_argument("--swarm", help="with --scenario: the swarm id (default: the scenario's [agent] swarm_id)")
    view.add_argument("--connect", metavar="ENDPOINT",
                      help="with --scenario: a Zenoh endpoint to connect to as a client (a router, or a run's observer)")
    view.add_argument("--zenoh", metavar="FILE", help="with --scenario: Zenoh settings instead of --connect")
    view.add_argument("--peer-roster", metavar="FILE", help="with --scenario: the roster signed states are checked against")
    view.add_argument("--epoch", type=float, metavar="UNIX_S",
                      help="with --scenario: the swarm time of t = 0 (default: the first state heard)")
    add_server_arguments(view)
    view.set_defaults(func=cmd_view)


def _explicit_attachment(args):
    from sim_bridge.swarm.attachment import Attachment, AttachError
    from sim_bridge.swarm.options import swarm_sections
    from swarm_agent.config.scenario import load_scenario

    if (args.connect is None) == (args.zenoh is None):
        raise AttachError("--connect/--zenoh", "give one: where the swarm's sessions are reached")
    scenario = load_scenario(args.scenario, args.set)
    sections = swarm_sections(scenario)
    if sections.security.authenticated and args.peer_roster is None:
        raise AttachError("--peer-roster", "the scenario's states are signed ([security] peer_auth): the roster is needed")
    return Attachment(config=args.scenario, overrides=tuple(args.set), swarm_id=args.swarm or sections.agent.swarm_id,
                      zenoh=args.zenoh, connect=args.connect, peer_roster=args.peer_roster if sections.security.authenticated else None,
                      epoch_unix_s=args.epoch)


def _serve_until_interrupted(source, args) -> int:
    from sim_bridge.view.server import ServerSettings, ViewServer

    with ViewServer(source, ServerSettings(args.host, args.port, args.rate)) as server:
        print(f"swarm view: {server.url}", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:  # how a viewer is meant to end
            pass
        print(_stats_line(server.stats()), file=sys.stderr)
    return EXIT_OK


def _stats_line(stats: dict) -> str:
    return (f"swarm view: {stats['frames']} frames, {stats['frames_sent']} sent, "
            f"{stats['frames_dropped']} dropped for clients still busy")


def cmd_view(args) -> int:
    from sim_bridge.swarm.attachment import Attachment, AttachError
    from sim_bridge.swarm.options import swarm_sections
    from sim_bridge.view.live import LiveSource, open_observer
    from sim_bridge.view.replay import ReplayError, ReplaySource, load_replay
    from sim_bridge.view.server import ServerError
    from swarm_agent.config.scenario import load_scenario

    try:
        modes = [m for m in (args.path, args.live, args.scenario) if m is not None]
        if len(modes) != 1:
            raise AttachError("swarm-sim view", "give one of RUN_DIR (replay), --live OUT_DIR or --scenario (live)")
        if args.path is not None:
            return _serve_until_interrupted(ReplaySource(load_replay(args.path, args.encounter)), args)
        attachment = Attachment.read(args.live) if args.live is not None else _explicit_attachment(args)
        scenario = load_scenario(attachment.config, attachment.overrides)
        sections = swarm_sections(scenario)
        observer = open_observer(attachment, sections.security.window_s, sections.security.max_verifications_per_peer)
        try:
            source = LiveSource(observer, scenario, sections.agent.peer_stale_after_s,
                                lambda: attachment.epoch_unix_s, attachment.duration_s)
            return _serve_until_interrupted(source, args)
        finally:
            observer.close()
    except (AttachError, ReplayError, ServerError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONFIG


class RunView:
    """The page of a swarm run (``swarm-sim run --view``): served from the launcher's own
    observer once the run has started, stopped when the run ends."""

    def __init__(self, args):
        from sim_bridge.view.server import ServerSettings

        self.settings = ServerSettings(args.view_host, args.view_port, args.view_rate) if args.view else None
        self.server = None

    def attach(self, run) -> None:
        from sim_bridge.view.live import LiveSource
        from sim_bridge.view.server import ViewServer

        if self.settings is None:
            return
        source = LiveSource(run.observer, run.scenario, run.agent_settings.peer_stale_after_s,
                            lambda: run.epoch_unix_s, run.duration_s)
        self.server = ViewServer(source, self.settings).start()
        print(f"swarm view: {self.server.url}", file=sys.stderr, flush=True)

    def __enter__(self) -> "RunView":
        return self

    def __exit__(self, *exc) -> None:
        if self.server is not None:
            self.server.stop()
            print(_stats_line(self.server.stats()), file=sys.stderr)
            self.server = None
