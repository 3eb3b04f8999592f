"""A second process for the PeerLink tests: opens its own PeerLink and publishes.

    python tests/swarm_agent/transport/peer_echo.py --connect tcp/127.0.0.1:PORT --swarm S --id 7 --peer 1 --count 50

Waits for the peer's liveliness token, publishes ``count`` states (seq 1..count, position
(seq, id)), keeps polling until it has heard the peer or times out, then prints one JSON line
{"heard": [seq, ...], "joined": [...]} and exits 0 (2 if the peer never appeared).
With ``--leave-open`` it opens the link and exits without closing it (exit-hook check).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from swarm_agent.messages import PeerState  # noqa: E402
from swarm_agent.transport.peers import PeerLink  # noqa: E402
from swarm_agent.config.zenoh_settings import ZenohSettings  # noqa: E402


def report_of(out: str) -> dict:
    """The JSON line this helper prints, from its standard output, where Zenoh's own log lines
    (an error at a session's close, say) may come after it."""
    return json.loads([line for line in out.splitlines() if line.startswith("{")][-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--mode", default="peer", choices=["peer", "client"])
    ap.add_argument("--swarm", required=True)
    ap.add_argument("--id", type=int, required=True)
    ap.add_argument("--peer", type=int, required=True)
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--leave-open", action="store_true")
    args = ap.parse_args()

    patient = {"transport/link/tx/queue/congestion_control/drop/wait_before_drop": 50_000}  # as the tests
    link = PeerLink(ZenohSettings(mode=args.mode, connect=[args.connect], extra_json5=patient), args.swarm, args.id)
    if args.leave_open:
        link.open()
        print(json.dumps({"open": True}), flush=True)
        return 0  # no close: the module's exit hook must close the session

    with link:
        if not link.wait_for_peers([args.peer], args.timeout):
            print(json.dumps({"error": "peer never appeared"}), flush=True)
            return 2
        heard: list[int] = []
        for seq in range(1, args.count + 1):
            link.publish(PeerState(args.id, seq, time.time(), (float(seq), float(args.id)),
                                   (float(seq) + 1.0, float(args.id)), 0.0, 20.0))
            heard += [s.seq for s, _ in link.poll() if s.vehicle_id == args.peer]
            time.sleep(0.005)
        deadline = time.monotonic() + args.timeout
        while not heard and time.monotonic() < deadline:
            heard += [s.seq for s, _ in link.poll() if s.vehicle_id == args.peer]
            time.sleep(0.005)
        joined = [vid for kind, vid in link.events() if kind == "joined"]
        print(json.dumps({"heard": heard, "joined": joined}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
