"""What a truth sample costs the SITL's loop to publish, express against batched.

    .venv/bin/python -m benchmarks.bench_truth [--aircraft 50] [--steps 400]

A SITL publishes each of its aircraft's TruthState at 20 Hz (``sim_bridge/sitl/truth_zenoh.py``).
Here one session publishes ``--aircraft`` truth keys a step, as a SITL does, to an observer
session on loopback subscribed to them all, once with express puts (each written to the
socket in the calling thread) and once without (Zenoh's transmit task batches them); it prints
the wall time per put in the publishing thread and how many samples reached the observer.
"""

from __future__ import annotations

import argparse
import socket
import time

import zenoh

from sim_bridge.sitl.truth import TruthState
from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import all_truth_key_expr, truth_key

SWARM = "bench"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _truth(sysid: int) -> TruthState:
    return TruthState(sysid=sysid, mode=15, armed=True, sim_time_s=1.0, lat_deg=47.0, lon_deg=8.0, east_m=100.0 * sysid,
                      north_m=0.0, alt_m=100.0, heading_cw_from_north_rad=0.0, phi_ccw_from_east_rad=1.57,
                      bank_rad=0.0, airspeed_m_s=20.0, groundspeed_m_s=20.0, vel_east_m_s=0.0, vel_north_m_s=20.0,
                      yaw_rate_rad_s=0.0)


def per_put_us(session, observer, aircraft: int, steps: int, express: bool) -> tuple[float, int]:
    pubs = [session.declare_publisher(truth_key(SWARM, sysid), congestion_control=zenoh.CongestionControl.DROP,
                                      express=express) for sysid in range(1, aircraft + 1)]
    time.sleep(0.5)  # the observer's interest reaches the publishers
    payloads = [_truth(sysid).encode() for sysid in range(1, aircraft + 1)]
    spent = 0.0
    for _ in range(steps):
        t = time.perf_counter()
        for pub, payload in zip(pubs, payloads):
            pub.put(payload)
        spent += time.perf_counter() - t
        time.sleep(0.002)
    time.sleep(0.5)
    received = 0
    while observer.try_recv() is not None:
        received += 1
    for pub in pubs:
        pub.undeclare()
    return 1e6 * spent / (aircraft * steps), received


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aircraft", type=int, default=50)
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    zenoh.init_log_from_env_or("error")
    observer_session = zenoh.open(build_zenoh_config(ZenohSettings(listen=(endpoint,))))
    sitl_session = zenoh.open(build_zenoh_config(ZenohSettings(connect=(endpoint,))))
    try:
        observer = observer_session.declare_subscriber(all_truth_key_expr(SWARM), zenoh.handlers.RingChannel(10 ** 6))
        sent = args.aircraft * args.steps
        results = {express: per_put_us(sitl_session, observer, args.aircraft, args.steps, express)
                   for express in (True, False)}
    finally:
        sitl_session.close()
        observer_session.close()
    print(f"{args.aircraft} aircraft, {args.steps} steps ({sent} puts each way)")
    for express, (us, received) in results.items():
        print(f"  {'express' if express else 'batched':8s} {us:6.1f} us a put in the publishing thread, "
              f"{received} of {sent} received")
    print(f"  express / batched: {results[True][0] / results[False][0]:.1f}x")


if __name__ == "__main__":
    main()
