"""Peer-state delivery latency between two agent processes over Zenoh on loopback.

    .venv/bin/python -m benchmarks.bench_peers [--count 2000] [--rate 100]

A child process publishes PeerStates through a PeerLink (peer mode), stamping each with
CLOCK_MONOTONIC, which Linux shares between processes; this process receives them through its
own PeerLink, polled every 0.2 ms as an agent's loop would drain it, and takes the drain time
as the arrival time (so the figures include up to 0.2 ms of polling).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time

import numpy as np

from swarm_agent.messages import PeerState
from swarm_agent.transport.peers import PeerLink
from swarm_agent.config.zenoh_settings import ZenohSettings

SWARM = "bench"


def publisher(port: int, count: int, rate_hz: float) -> None:
    with PeerLink(ZenohSettings(listen=[f"tcp/127.0.0.1:{port}"]), SWARM, 2) as link:
        link.wait_for_peers([1], timeout_s=10.0)
        time.sleep(0.5)
        period = 1.0 / rate_hz
        next_t = time.monotonic()
        for seq in range(1, count + 1):
            link.publish(PeerState(2, seq, time.monotonic(), (float(seq), 0.0), (0.0, 0.0), 0.0, 12.0))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--publisher-port", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher_port:
        publisher(args.publisher_port, args.count, args.rate)
        return
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_peers", "--publisher-port", str(port),
                              "--count", str(args.count), "--rate", str(args.rate)])
    delays = []
    try:
        with PeerLink(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]), SWARM, 1) as link:
            deadline = time.monotonic() + args.count / args.rate + 20.0
            while child.poll() is None and time.monotonic() < deadline:
                for state, arrived in link.poll():
                    delays.append(arrived - state.time_s)
                time.sleep(0.0002)
            for state, arrived in link.poll():
                delays.append(arrived - state.time_s)
    finally:
        child.wait(timeout=30)
    d = np.array(delays) * 1e3
    print(f"{len(d)} of {args.count} states delivered at {args.rate:g} Hz")
    print(f"latency ms: p50 {np.percentile(d, 50):.3f}  p99 {np.percentile(d, 99):.3f}  max {d.max():.3f}")


if __name__ == "__main__":
    main()
