"""Conformance of the start-up: straight after boot, on the ground, before the pre-arm checks pass."""

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.firmware import ARDUPLANE

BOTH = [ARDUPLANE, "our_sitl"]


@pytest.mark.parametrize("booted", BOTH, indirect=True)
def test_arming_before_the_pre_arm_checks_pass_is_refused(booted):
    booted.heartbeat()
    result = booted.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result in (mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
    hb = booted.heartbeat()
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize("booted", BOTH, indirect=True)
def test_before_the_gps_fix_system_time_carries_no_utc(booted):
    assert booted.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 2e5) \
        == mavlink.MAV_RESULT_ACCEPTED
    early = booted.wait(lambda m: m.get_type() == "SYSTEM_TIME", what="SYSTEM_TIME")
    assert early.time_boot_ms < 8_000 and early.time_unix_usec == 0
