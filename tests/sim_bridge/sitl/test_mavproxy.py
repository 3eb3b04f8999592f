"""A real outside client: MAVProxy connects, switches to GUIDED, arms and reads the position; and
keys our SITL with its `signing setup`, after which its key is our agent's and unsigned commands fail."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.core.frames import GeoOrigin
from swarm_agent.transport.mavlink_link import AutopilotSettings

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


@pytest.mark.slow
def test_mavproxy_signing_setup_keys_our_sitl_for_mavproxy_and_the_agent_not_for_the_unsigned(sitl_factory, tmp_path):
    proc = sitl_factory("--speedup", "5", "--sysid", "1")
    mp = MavProxy(proc.port(), tmp_path)
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{proc.port()}", system_id=1,
                                       signing_key=hashlib.sha256(b"fleet-passphrase").digest()),  # MAVProxy's key
                     GeoOrigin(-35.363262, 149.165237, 584.0))
    try:
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Received \d+ parameters")
        mp.send("module load signing")
        mp.send("signing setup fleet-passphrase")
        mp.expect(r"Setup signing key")
        mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        link.open()
        link.wait_heartbeat(10.0)
        link.request_streams()
        unsigned = proc.connect()
        sitl_factory.clients.append(unsigned)
        unsigned.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        acks = [m for m in unsigned.collect(2.0, "COMMAND_ACK") if m.target_component == unsigned.conn.mav.srcComponent]
        assert acks == []
        assert not unsigned.recv_type("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
    finally:
        link.close()
        mp.stop()
