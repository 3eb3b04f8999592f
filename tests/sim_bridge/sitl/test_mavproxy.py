"""A real outside client: MAVProxy connects, switches to GUIDED, arms and reads the position."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

pytest.importorskip("MAVProxy")

from tests.mavproxy import MavProxy  # noqa: E402


def test_mavproxy_guided_arm_and_position(sitl_factory, tmp_path):
    proc = sitl_factory("--speedup", "5", "--sysid", "1")
    mp = MavProxy(proc.port(), tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Received \d+ parameters")
        mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("status GLOBAL_POSITION_INT")
        m = mp.expect(r"GLOBAL_POSITION_INT \{.*lat : (-?\d+), lon : (-?\d+)")
        lat, lon = int(m.group(1)) / 1e7, int(m.group(2)) / 1e7
        assert abs(lat - (-35.363262)) < 0.01 and abs(lon - 149.165237) < 0.01

        # the vehicle itself says GUIDED and armed to a second client
        c = proc.connect()
        sitl_factory.clients.append(c)
        hb = c.recv_type("HEARTBEAT")
        assert hb.custom_mode == mavlink.PLANE_MODE_GUIDED
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        mp.stop()
