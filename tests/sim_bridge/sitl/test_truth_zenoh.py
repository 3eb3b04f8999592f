"""Ground truth over Zenoh, from a SITL subprocess to a subscriber in the test process."""

from __future__ import annotations

import json
import math
import socket
import time

import zenoh

from sim_bridge.sitl.truth import TruthState
from swarm_agent.core.frames import GeoOrigin, geodetic_to_enu
from swarm_agent.messages import all_truth_key_expr, truth_key


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_truth_published_on_zenoh(sitl_factory):
    port = _free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        sub = session.declare_subscriber(all_truth_key_expr("t1"), zenoh.handlers.RingChannel(256))
        proc = sitl_factory("--speedup", "5", "--sysid", "3", "--heading-deg", "90", "--swarm-id", "t1",
                            "--truth-zenoh", "--zenoh-connect", f"tcp/127.0.0.1:{port}",
                            "--swarm-origin=-35.363262,149.164237,584", "--start", "100,50")
        samples = []
        deadline = time.monotonic() + 30
        while len(samples) < 20 and time.monotonic() < deadline:
            s = sub.try_recv()
            if s is None:
                time.sleep(0.01)
                continue
            assert str(s.key_expr) == truth_key("t1", 3)
            samples.append(TruthState.decode(bytes(s.payload.to_bytes())))
        assert len(samples) >= 20
        first, last = samples[0], samples[-1]
        assert first.sysid == 3 and first.mode == 0 and not first.armed
        assert math.isclose(first.heading_cw_from_north_rad, math.pi / 2, abs_tol=1e-6)
        assert abs(first.phi_ccw_from_east_rad) < 1e-6  # flying east: phi = 0
        assert last.sim_time_s > first.sim_time_s
        dt = last.sim_time_s - first.sim_time_s
        assert math.isclose(last.east_m - first.east_m, 20.0 * dt, rel_tol=0.01)
        # East/North are in the swarm frame (about the swarm origin, not home)
        assert math.isclose(first.east_m, 100.0 + 20.0 * first.sim_time_s, abs_tol=0.5)
        assert abs(first.north_m - 50.0) < 1e-6
        e, n, _ = geodetic_to_enu(first.lat_deg, first.lon_deg, first.alt_m, GeoOrigin(-35.363262, 149.164237, 584))
        assert math.dist((e, n), (first.east_m, first.north_m)) < 0.1
        assert proc.alive()
        sub.undeclare()
    finally:
        session.close()
