"""swarm-router: a Zenoh router for agents on several hosts (client mode, star topology).

Since Zenoh 1.9 routers do not relay between peers, so agents on other hosts connect to it as
*clients* (``config/zenoh/client-router.toml``). A real ``zenohd`` serves the same purpose.

    swarm-router --listen tcp/0.0.0.0:7447
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading


def main(argv: list[str] | None = None) -> int:
    import zenoh

    p = argparse.ArgumentParser(prog="swarm-router", description=__doc__.splitlines()[0])
    p.add_argument("--listen", action="append", default=[], help="endpoint, e.g. tcp/0.0.0.0:7447 (repeatable)")
    args = p.parse_args(argv)
    listen = args.listen or ["tcp/0.0.0.0:7447"]
    zenoh.init_log_from_env_or("error")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/delay", "0")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = zenoh.open(conf)
    try:
        print(f"swarm-router listening on {', '.join(listen)}", flush=True)
        stop.wait()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
