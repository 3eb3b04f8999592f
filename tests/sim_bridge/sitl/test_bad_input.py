"""Malformed and unwanted input is dropped, counted (STAT_* parameters) and never crashes the SITL."""

from __future__ import annotations

import hashlib
import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED


def _frame(msg) -> bytearray:
    enc = mavlink.MAVLink(None, 255, mavlink.MAV_COMP_ID_MISSIONPLANNER)
    return bytearray(msg.pack(enc))


def _arm_frame(sysid: int = 1) -> bytearray:
    return _frame(mavlink.MAVLink_command_long_message(sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                       1, 0, 0, 0, 0, 0, 0))


def _still_answers(c) -> None:
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED


def test_random_bytes_are_dropped_and_counted(sitl):
    proc, c = sitl
    rng = random.Random(1234)
    for _ in range(20):
        c.conn.write(rng.randbytes(1000))
    c.sleep_sim(1.0)
    _still_answers(c)
    assert c.param_get("STAT_RX_GARBAGE") > 0
    assert c.param_get("STAT_RX_DROPPED") > 0
    assert proc.alive()


def test_bad_crc_is_dropped_and_counted(sitl):
    _, c = sitl
    frame = _arm_frame()
    frame[-1] ^= 0xFF
    c.conn.write(bytes(frame))
    _still_answers(c)
    assert c.param_get("STAT_RX_BADCRC") == 1
    assert not c.recv_type("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_truncated_packet_then_valid_one_resynchronises(sitl):
    _, c = sitl
    frame = _arm_frame()
    c.conn.write(bytes(frame[: len(frame) // 2]))
    # the next frame completes the truncated one: a CRC failure, then the framer resyncs
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
    assert c.param_get("STAT_RX_BADCRC") >= 1


@pytest.mark.slow
def test_truncated_packet_alone_is_expired_and_counted(sitl):
    import time

    _, c = sitl
    frame = _arm_frame()
    c.conn.write(bytes(frame[:9]))
    time.sleep(1.5)  # an incomplete frame is dropped after 0.5 s of wall time without more bytes
    assert c.param_get("STAT_RX_TRUNC") == 1
    _still_answers(c)


def test_unknown_message_id_is_counted(sitl):
    _, c = sitl
    frame = bytearray([0xFD, 2, 0, 0, 0, 255, 190, 0x0F, 0x27, 0x00, 1, 2, 0x12, 0x34])  # id 9999
    c.conn.write(bytes(frame))
    _still_answers(c)
    assert c.param_get("STAT_RX_UNKNOWN") == 1


def test_unknown_command_is_unsupported(sitl):
    _, c = sitl
    assert c.command_long(31999) == mavlink.MAV_RESULT_UNSUPPORTED
    assert c.command_int(31998) == mavlink.MAV_RESULT_UNSUPPORTED
    assert c.command_long(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1) == mavlink.MAV_RESULT_UNSUPPORTED
    assert c.param_get("STAT_CMD_UNSUP") == 3


def test_nan_inf_and_out_of_range_parameters_are_denied(sitl):
    _, c = sitl
    nan, inf = math.nan, math.inf
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, nan) == DENIED
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, inf) == DENIED
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) == DENIED
    assert c.command_long(mavlink.MAV_CMD_DO_SET_MODE, 1, nan) == DENIED
    assert c.command_long(mavlink.MAV_CMD_DO_SET_MODE, 1, 1e30) == DENIED
    assert c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, nan, 1e5) == DENIED
    assert c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -inf) == DENIED
    assert c.command_int(mavlink.MAV_CMD_DO_REPOSITION, -1, 1, x=int(95e7), y=0) == DENIED
    assert c.command_long(mavlink.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, nan, nan, 100) == DENIED
    assert c.set_mode("GUIDED") == ACCEPTED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 720, 5) == DENIED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, inf) == DENIED
    assert c.param_get("STAT_CMD_BAD") == 11
    # bad setpoints are dropped and counted
    c.mav.set_attitude_target_send(0, c.sysid, 1, 198, [nan, 0, 0, 0], 0, 0, 0, 0)
    c.mav.set_attitude_target_send(0, c.sysid, 1, 198, [0, 0, 0, 0], 0, 0, 0, 0)
    c.mav.param_set_send(c.sysid, 1, b"ROLL_LIMIT_DEG", nan, mavlink.MAV_PARAM_TYPE_REAL32)
    assert c.recv_type("PARAM_VALUE", pred=lambda m: m.param_id == "ROLL_LIMIT_DEG").param_value == 45
    assert c.param_get("STAT_SP_BAD") == 2
    assert c.param_get("STAT_PARAM_BAD") == 1
    c.wait_mode("GUIDED")


def test_messages_for_other_systems_are_not_acted_on_but_passed_on_to_the_other_clients(sitl):
    proc, c = sitl
    other = proc.connect()
    other.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    c.mav.command_long_send(42, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mavlink.PLANE_MODE_GUIDED, 0, 0, 0, 0, 0)
    c.mav.param_set_send(42, 1, b"ROLL_LIMIT_DEG", 20, mavlink.MAV_PARAM_TYPE_REAL32)
    c.mav.command_long_send(1, 77, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mavlink.PLANE_MODE_GUIDED, 0, 0, 0, 0, 0)
    acks = [m for m in c.collect(3.0) if m.get_type() == "COMMAND_ACK"]
    assert acks == []
    passed_on = [m for m in other.collect(3.0) if m.get_type() in ("COMMAND_LONG", "PARAM_SET")]
    assert [(m.target_system, m.target_component) for m in passed_on] == [(42, 1), (42, 1), (1, 77)]
    other.close()
    assert c.recv_type("HEARTBEAT").custom_mode == mavlink.PLANE_MODE_MANUAL
    assert c.param_get("ROLL_LIMIT_DEG") == 45
    assert c.param_get("STAT_RX_OTHERTGT") == 3


def test_mavftp_gets_a_nak(sitl):
    _, c = sitl
    payload = [0] * 251
    payload[0], payload[3] = 7, 4  # seq 7, OpenFileRO
    c.mav.file_transfer_protocol_send(0, c.sysid, 1, payload)
    reply = c.recv_type("FILE_TRANSFER_PROTOCOL")
    assert reply.payload[3] == 129  # NAK
    assert reply.payload[5] == 4 and reply.payload[0] == 8


def test_signing_rejects_unsigned_and_counts(sitl_factory):
    passphrase = "swarm-test"
    key = hashlib.sha256(passphrase.encode()).digest()
    proc = sitl_factory("--speedup", "10", "--signing-key", passphrase)
    unsigned = proc.connect()
    sitl_factory.clients.append(unsigned)
    assert unsigned.hb.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED  # the vehicle signs
    unsigned.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert [m for m in unsigned.collect(2.0) if m.get_type() == "COMMAND_ACK"] == []
    signed = proc.connect(signing_key=key)
    sitl_factory.clients.append(signed)
    assert signed.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
    assert signed.param_get("STAT_RX_BADSIG") >= 1
    wrong = proc.connect()
    sitl_factory.clients.append(wrong)
    wrong.conn.setup_signing(hashlib.sha256(b"wrong").digest(), sign_outgoing=True,
                             allow_unsigned_callback=lambda *_: True)  # still reads the vehicle
    wrong.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    wrong.collect(2.0)
    assert not signed.recv_type("HEARTBEAT").base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert signed.param_get("STAT_RX_BADSIG") >= 2
    assert proc.alive()


def test_setup_signing_with_a_start_time_beyond_48_bits_is_refused_and_counted(sitl):
    """The signature carries 48 bits of the timestamp; pymavlink could not even pack one past 64
    (the vehicle's next message raised, and its telemetry with it)."""
    proc, c = sitl
    c.mav.setup_signing_send(1, 1, list(hashlib.sha256(b"key").digest()), 2**64 - 1)
    _still_answers(c)  # unsigned: the signing is unchanged
    assert c.param_get("STAT_CMD_BAD") == 1
    assert proc.alive()


def test_the_interval_of_a_message_id_beyond_16_bits_is_denied(sitl):
    """MESSAGE_INTERVAL could not carry its id: asked for it, the vehicle raised after its ACK."""
    _, c = sitl
    assert c.command_long(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 70000) == DENIED
    assert c.param_get("STAT_RX_MALFORM") == 0
