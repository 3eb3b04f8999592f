"""The agent's autopilot link with MAVLink 2 signing, over real sockets, on the firmware (the
companion's SERIAL1) and on our SITL: with the autopilot's key it is heard and its commands are
taken (the firmware in flight banks as it asks) while a second client's unsigned or wrongly
signed ones are not; with another key, a key
the autopilot does not have, or an autopilot whose clock is behind, it fails at start-up with
BAD_SIGNATURE saying which, instead of flying."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import bring_up
from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.autopilots.base import AutopilotError, ErrorKind
from swarm_agent.core.frames import GeoOrigin
from swarm_agent.messages import Setpoint
from swarm_agent.transport.mavlink_link import AutopilotSettings
from tests.keyed_autopilot import AUTOPILOTS, SYSID, KeyedAutopilot

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(2, 34))
HEARTBEAT_WAIT_S = 10.0


@pytest.fixture(params=AUTOPILOTS)
def autopilot(request, tmp_path):
    ap = KeyedAutopilot(request.param, tmp_path).start()
    try:
        yield ap
    finally:
        ap.stop()


def _keyed(autopilot: KeyedAutopilot) -> KeyedAutopilot:
    trusted = autopilot.client(autopilot.trusted, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    trusted.heartbeat()
    trusted.conn.mav.setup_signing_send(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, list(KEY), 0)
    trusted.conn.setup_signing(KEY, sign_outgoing=True)
    assert trusted.heartbeat()._signed
    trusted.close()
    return autopilot


def _link(autopilot: KeyedAutopilot, key: bytes | None) -> ArduPlane:
    link = ArduPlane(AutopilotSettings(url=autopilot.companion, system_id=SYSID, signing_key=key),
                     GeoOrigin(51.5, -0.1, 50.0))
    link.open()
    return link


def test_a_link_with_the_autopilots_key_is_heard_and_its_commands_taken(autopilot):
    link = _link(_keyed(autopilot), KEY)
    try:
        link.wait_heartbeat(HEARTBEAT_WAIT_S)
        link.request_streams()  # each SET_MESSAGE_INTERVAL until ACCEPTED
        assert link.read_parameter("SYSID_THISMAV") == SYSID
        assert link.counters["bad_signature"] == 0
    finally:
        link.close()


@pytest.mark.firmware
def test_the_firmware_in_flight_engages_and_banks_as_the_signed_link_asks(tmp_path):
    autopilot = _keyed(KeyedAutopilot("arduplane", tmp_path).start())
    ground = autopilot.client(autopilot.trusted, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    link = None
    try:
        bring_up(ground.conn, sysid=SYSID)  # SERIAL0: unsigned is taken there, the key or not
        link = _link(autopilot, KEY)
        link.wait_heartbeat(HEARTBEAT_WAIT_S)
        link.request_streams()
        link.engage_guided()
        link.hold_speed_and_altitude(22.0, 60.0)
        right_bank = Setpoint(0, -0.15, math.radians(25.0), 22.0, 60.0)
        samples = []
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and (len(samples) < 2 or samples[-1].swarm_time_s - samples[0].swarm_time_s < 5.0):
            link.send_setpoint(right_bank)
            samples += link.poll(timeout_s=0.05)
        assert samples and samples[-1].guided
        assert samples[-1].turn_rate_rad_s < -0.05  # turning right (clockwise), as banked
        assert link.counters["bad_signature"] == 0
    finally:
        if link is not None:
            link.close()
        ground.close()
        autopilot.stop()


@pytest.mark.parametrize("other_key", [None, WRONG_KEY], ids=["unsigned", "wrongly signed"])
def test_a_second_clients_command_not_signed_with_the_key_is_refused_while_the_links_are_taken(autopilot, other_key):
    link = _link(_keyed(autopilot), KEY)
    other = autopilot.client(autopilot.other, other_key, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    try:
        link.wait_heartbeat(HEARTBEAT_WAIT_S)
        assert not other.answered()
        link.request_streams()
    finally:
        other.close()
        link.close()


@pytest.mark.slow
def test_a_link_with_another_key_fails_at_start_up_with_bad_signature(autopilot):
    link = _link(_keyed(autopilot), WRONG_KEY)
    try:
        with pytest.raises(AutopilotError) as raised:
            link.wait_heartbeat(HEARTBEAT_WAIT_S)
    finally:
        link.close()
    assert raised.value.kind is ErrorKind.BAD_SIGNATURE
    assert "signed with another key than ours" in str(raised.value)


@pytest.mark.slow
def test_a_link_that_signs_fails_at_start_up_when_the_autopilot_has_no_key(autopilot):
    link = _link(autopilot, KEY)
    try:
        with pytest.raises(AutopilotError) as raised:
            link.wait_heartbeat(HEARTBEAT_WAIT_S)
    finally:
        link.close()
    assert raised.value.kind is ErrorKind.BAD_SIGNATURE
    assert "not signed, while we sign" in str(raised.value)


@pytest.mark.slow
def test_a_link_to_an_autopilot_whose_signatures_are_behind_its_clock_fails_saying_so():
    """An autopilot, signing with our key, whose clock is two minutes behind ours (one without GPS
    time yet resumes where it last saved its clock): pymavlink takes no new stream a minute behind."""
    stop = threading.Event()
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)

        def autopilot():
            conn, _ = server.accept()
            encoder = mavlink.MAVLink(None, SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1)
            encoder.signing.secret_key, encoder.signing.sign_outgoing = KEY, True
            encoder.signing.timestamp = int((time.time() - 1_420_070_400 - 120) * 100_000)
            heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                          0, 0, mavlink.MAV_STATE_STANDBY, 3)
            with conn:
                while not stop.wait(0.05):
                    try:
                        conn.sendall(heartbeat.pack(encoder))
                    except OSError:  # the link closed first
                        return

        thread = threading.Thread(target=autopilot, daemon=True)
        thread.start()
        link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{server.getsockname()[1]}", system_id=SYSID,
                                           signing_key=KEY), GeoOrigin(51.5, -0.1, 50.0))
        link.open()
        try:
            with pytest.raises(AutopilotError) as raised:
                link.wait_heartbeat(2.0)
        finally:
            link.close()
            stop.set()
            thread.join()
    assert raised.value.kind is ErrorKind.BAD_SIGNATURE
    assert "signed with our key, but its timestamps are more than a minute behind ours" in str(raised.value)
