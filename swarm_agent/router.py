"""swarm-router: a Zenoh router for agents on several hosts (client mode, star topology).

Since Zenoh 1.9 routers do not relay between peers, so agents on other hosts connect to it as
*clients* (``config/zenoh/client-router.toml``). A real ``zenohd`` serves the same purpose.

    swarm-router --listen tcp/0.0.0.0:7447
    swarm-router --listen tcp/0.0.0.0:7447 --connect tcp/10.0.0.5:7447   (a second host's router)
    swarm-router --listen tls/0.0.0.0:7447 --credentials keys/ --swarm SWARM

With ``--credentials`` (a directory made by ``swarm-keys generate --tls``) the router takes only
clients with a certificate of the swarm's authority (mutual TLS), and its access control lets
each vehicle of the roster there publish only under its own keys (docs/security.md, "The
router"); a revoked vehicle gets no permission at all. The roster is watched while the router
runs: a vehicle revoked there loses its sessions and permissions within ``--roster-check-period``
and the clients' reconnection. SIGHUP re-reads roster and certificates at once.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from swarm_agent.transport.zenoh_router import READY_LINE, ROSTER_CHECK_PERIOD_S, SwarmRouter


def main(argv: list[str] | None = None) -> int:
    import zenoh

    from swarm_agent.config.errors import ConfigError
    from swarm_agent.exit_codes import EXIT_CONFIG
    from swarm_agent.messages import valid_swarm_id

    p = argparse.ArgumentParser(prog="swarm-router", description=__doc__.splitlines()[0])
    p.add_argument("--listen", action="append", default=[], help="endpoint, e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[],
                   help="another router's endpoint: the two route between their clients (repeatable)")
    p.add_argument("--credentials", type=Path, help="TLS certificates and roster (swarm-keys generate --tls)")
    p.add_argument("--swarm", help="with --credentials: the swarm id its access control is for")
    p.add_argument("--roster-check-period", type=float, default=ROSTER_CHECK_PERIOD_S, metavar="S",
                   help=f"with --credentials: wall seconds between looks at the roster (default {ROSTER_CHECK_PERIOD_S:g})")
    args = p.parse_args(argv)
    listen = args.listen or ["tcp/0.0.0.0:7447"]
    if args.credentials is not None and not valid_swarm_id(args.swarm):
        print("error: --credentials needs --swarm: the swarm id (letters, digits, '_', '.', '-')", file=sys.stderr)
        return EXIT_CONFIG
    zenoh.init_log_from_env_or("error")
    logging.basicConfig(level="INFO", format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        router = SwarmRouter(listen, args.credentials, args.swarm, args.connect, args.roster_check_period)
        router.open()
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    stop, reload = threading.Event(), threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    signal.signal(signal.SIGHUP, lambda *_: reload.set())
    try:
        print(f"{READY_LINE} on {', '.join(listen)}", flush=True)
        # with a timeout: a signal that lands on one of Zenoh's threads only sets a flag, which
        # the main thread must come back to the interpreter to act on
        while not stop.wait(0.05):
            if reload.is_set():
                reload.clear()
                router.reload()
            else:
                router.poll()
    finally:
        router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
