"""Conformance of MAVLink 2 signing: a key set with SETUP_SIGNING on the companion's link, then
required there on every command and put on what the autopilot sends; and kept across a restart
(the firmware's storage, our SITL's key store).

The firmware is asked on SERIAL1, the companion computer's port: ArduPilot always accepts
unsigned input on channel 0 (SERIAL0), which it takes to be a private link.
"""

from __future__ import annotations

import hashlib
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, free_instance
from tests.conformance.autopilot_client import AutopilotClient, Timeout
from tests.conformance.conftest import SPEEDUP, SYSID, start_our_sitl
from tests.firmware import ARDUPLANE, firmware_binary
from tests.keyed_autopilot import AUTOPILOTS, KeyedAutopilot

COMPANION = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
KEY = hashlib.sha256(b"conformance").digest()
WRONG_KEY = hashlib.sha256(b"not the key").digest()
SIGNING_EPOCH_US = 1_420_070_400 * 1_000_000  # 2015-01-01


def _arduplane(log_dir):
    # SERIAL1 speaks MAVLink 2 by the firmware's default (SERIAL1_PROTOCOL 2)
    sitl = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(45), speedup=SPEEDUP, sysid=SYSID),
                        log_path=log_dir / "arduplane.log").start()
    try:
        ground = sitl.connect()  # the firmware waits for SERIAL0 before it runs
        companion = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sitl.options.companion_port}", source_system=SYSID,
                                               source_component=COMPANION, retries=20)
    except BaseException:
        sitl.stop()
        raise

    def stop():
        ground.close()
        sitl.stop()

    return companion, stop


def _our_sitl(log_dir):
    return start_our_sitl(log_dir, ["--ground-start"], source_system=SYSID, source_component=COMPANION)


@pytest.fixture(params=[ARDUPLANE, "our_sitl"])
def companion(request, tmp_path):
    conn, stop = {"arduplane": _arduplane, "our_sitl": _our_sitl}[request.param](tmp_path)
    client = AutopilotClient(conn, SYSID)
    try:
        client.heartbeat()
        yield client
    finally:
        conn.close()
        stop()


def _signature_time(client: AutopilotClient) -> int:
    """A signature timestamp (10 µs since 2015) a second ahead of the autopilot's own UTC, as a
    GPS-timed companion's: at a speed-up the autopilot's clock runs ahead of the wall clock."""
    utc = client.wait(lambda m: m.get_type() == "SYSTEM_TIME" and m.time_unix_usec, sim_s=30.0, what="UTC")
    return (utc.time_unix_usec - SIGNING_EPOCH_US) // 10 + 100_000


def _signed_with(key: bytes, timestamp: int, message) -> bytes:
    """``message`` packed and signed with ``key`` by an encoder of our own."""
    encoder = mavlink.MAVLink(None, SYSID, COMPANION)
    encoder.signing.secret_key, encoder.signing.sign_outgoing, encoder.signing.timestamp = key, True, timestamp
    return message.pack(encoder)


REQUEST = mavlink.MAVLink_command_long_message(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)


def _answered(client: AutopilotClient, raw: bytes | None = None) -> bool:
    """Whether a REQUEST_MESSAGE (AUTOPILOT_VERSION), sent by the connection or as ``raw`` bytes,
    is answered within 3 s of autopilot time."""
    client.drain()
    if raw is None:
        client.conn.mav.send(REQUEST)
    else:
        client.conn.write(raw)
    try:
        client.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE,
                    sim_s=3.0, what="COMMAND_ACK")
        return True
    except Timeout:
        return False


def test_after_setup_signing_only_commands_signed_with_the_key_are_taken(companion):
    assert _answered(companion)  # no key yet: unsigned is fine
    companion.conn.mav.setup_signing_send(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, list(KEY), _signature_time(companion))
    companion.collect(1.0, "HEARTBEAT")
    assert not _answered(companion)  # unsigned: dropped
    assert not _answered(companion, _signed_with(WRONG_KEY, _signature_time(companion), REQUEST))  # another key
    companion.conn.setup_signing(KEY, sign_outgoing=True, initial_timestamp=_signature_time(companion))
    assert _answered(companion)
    heartbeat = companion.heartbeat()
    assert heartbeat._signed  # and what it sends is signed


@pytest.mark.slow
@pytest.mark.parametrize("kind", AUTOPILOTS)
def test_the_key_is_kept_across_a_restart(kind, tmp_path):
    autopilot = KeyedAutopilot(kind, tmp_path).start()
    try:
        trusted = autopilot.client(autopilot.trusted, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
        trusted.heartbeat()
        trusted.conn.mav.setup_signing_send(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, list(KEY),
                                            (int(time.time()) * 1_000_000 - SIGNING_EPOCH_US) // 10)
        trusted.conn.setup_signing(KEY, sign_outgoing=True)
        assert trusted.heartbeat()._signed  # taken
        trusted.close()
        autopilot.restart()
        signed, unsigned = autopilot.client(autopilot.companion, KEY), autopilot.client(autopilot.other)
        assert signed.heartbeat()._signed
        assert not unsigned.answered()
        unsigned.close()
        assert signed.answered()
        signed.close()
    finally:
        autopilot.stop()
