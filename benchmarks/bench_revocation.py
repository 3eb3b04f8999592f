"""How fast a running swarm-router cuts off a revoked vehicle, and what it costs the rest of the
swarm, against restarting the router process (the only way before the router watched its roster).

    .venv/bin/python -m benchmarks.bench_revocation [--trials 10] [--vehicles 12] [--rate 50]

A real swarm-router with mutual TLS and access control on loopback; every vehicle a client of its
own, holding its liveliness token and putting a state at ``--rate`` Hz; an observer subscribed to
states and tokens. Each trial revokes one more vehicle (the roster replaced whole, as ``swarm-keys revoke`` does)
and measures,
at the observer:

- **cut off**: from the revocation to its token's withdrawal, and to its last state heard;
- **gap**: the longest silence of every vehicle not revoked around the revocation (its
  session dropped with the router's and reconnected).

The peer: the same swarm, the router process stopped and started again on the same endpoint
(``swarm-sim run --fault restart:router``), measured for its gap in the same run.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import alive_key, state_key
from swarm_agent.security.keys import Roster, generate_keys, load_roster
from swarm_agent.security.tls import READERS, client_tls, generate_tls, vehicle_name
from swarm_agent.transport.zenoh_router import READY_LINE

SWARM = "bench"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Swarm:
    """The router, the vehicles' sessions putting states, the observer recording arrivals."""

    def __init__(self, keys: Path, vehicles: int, rate_hz: float):
        self.keys, self.endpoint = keys, f"tls/127.0.0.1:{_free_port()}"
        self.router = self._start_router()
        self.heard: dict[int, list[float]] = {vid: [] for vid in range(1, vehicles + 1)}
        self.withdrawn: dict[int, list[float]] = {vid: [] for vid in self.heard}
        self.observer = self._client("observer")
        self.observer.declare_subscriber(f"swarm/{SWARM}/state/*", self._on_state)
        self.observer.liveliness().declare_subscriber(f"swarm/{SWARM}/alive/*", self._on_token)
        self.sessions = {vid: self._client(vehicle_name(vid)) for vid in self.heard}
        self.tokens = [s.liveliness().declare_token(alive_key(SWARM, vid)) for vid, s in self.sessions.items()]
        self.stop = threading.Event()
        self.period_s = 1.0 / rate_hz
        self.thread = threading.Thread(target=self._put, daemon=True)
        self.thread.start()

    def _start_router(self) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-m", "swarm_agent.router", "--listen", self.endpoint,
                                 "--credentials", str(self.keys), "--swarm", SWARM],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert READY_LINE in proc.stdout.readline()
        return proc

    def restart_router(self) -> None:
        self.router.terminate()
        self.router.wait(10)
        self.router = self._start_router()

    def _client(self, name: str) -> zenoh.Session:
        return zenoh.open(build_zenoh_config(ZenohSettings(mode="client", connect=[self.endpoint],
                                                           extra_json5=client_tls(self.keys, name))))

    def _on_state(self, sample) -> None:
        self.heard[int(str(sample.key_expr).rsplit("/", 1)[1])].append(time.monotonic())

    def _on_token(self, sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            self.withdrawn[int(str(sample.key_expr).rsplit("/", 1)[1])].append(time.monotonic())

    def _put(self) -> None:
        while not self.stop.is_set():
            for vid, s in self.sessions.items():
                s.put(state_key(SWARM, vid), b"state")
            time.sleep(self.period_s)

    def gap_s(self, vid: int, around_s: float) -> float:
        """The longest silence of ``vid`` in the 3 s around ``around_s``."""
        t = [x for x in self.heard[vid] if around_s - 1.0 <= x <= around_s + 2.0]
        return max((b - a for a, b in zip(t, t[1:])), default=float("inf"))

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        for s in [*self.sessions.values(), self.observer]:
            s.close()
        self.router.terminate()
        self.router.wait(10)


def _revoke(path: Path, vehicle_id: int) -> float:
    """``vehicle_id`` revoked in the roster at ``path``, replaced whole as swarm-keys does; when."""
    roster = load_roster(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(Roster(roster.public_keys, roster.revoked | {vehicle_id}).to_toml(), encoding="utf-8")
    tmp.replace(path)
    return time.monotonic()


def _summary(values: list[float]) -> str:
    return f"p50 {statistics.median(values) * 1e3:7.1f} ms, max {max(values) * 1e3:7.1f} ms"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--vehicles", type=int, default=12)
    p.add_argument("--rate", type=float, default=50.0, help="states a second each vehicle puts")
    args = p.parse_args(argv)
    if args.trials >= args.vehicles:
        p.error("--trials revokes one vehicle each: fewer than --vehicles")
    with tempfile.TemporaryDirectory() as tmp:
        keys = Path(tmp) / "keys"
        ids = list(range(1, args.vehicles + 1))
        generate_keys(ids, keys)
        generate_tls(keys, [*(vehicle_name(i) for i in ids), *READERS], ["127.0.0.1"])
        swarm = Swarm(keys, args.vehicles, args.rate)
        try:
            time.sleep(2.0)  # every session admitted and putting
            withdrawal, last_state, gaps, restart_gaps = [], [], [], []
            for trial in range(args.trials):
                revoked = args.vehicles - trial
                at = _revoke(keys / "roster.toml", revoked)
                time.sleep(2.0)
                withdrawal.append(min(t for t in swarm.withdrawn[revoked] if t >= at) - at)
                last_state.append(max(0.0, max(swarm.heard[revoked]) - at))
                gaps += [swarm.gap_s(vid, at) for vid in range(1, revoked)]
                at = time.monotonic()
                swarm.restart_router()
                time.sleep(3.0)
                restart_gaps += [swarm.gap_s(vid, at) for vid in range(1, revoked)]
        finally:
            swarm.close()
    print(f"{args.trials} revocations, {args.vehicles} vehicles at {args.rate:g} Hz, through one TLS router")
    print(f"  revoked vehicle's token withdrawn after   {_summary(withdrawal)}")
    print(f"  revoked vehicle's last state heard after  {_summary(last_state)}")
    print(f"  others' longest silence, revocation       {_summary(gaps)}")
    print(f"  others' longest silence, router restarted {_summary(restart_gaps)}")
    print(f"  ratio, restart over revocation (p50)      {statistics.median(restart_gaps) / statistics.median(gaps):.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
