"""Conformance: the wind the autopilot reports (WIND), on the firmware and on our SITL: the
agent turns its course-rate commands into banks with it (docs/mavlink.md, "Wind")."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from tests.firmware import ARDUPLANE

pytestmark = pytest.mark.slow

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def _set(autopilot, name: str, value: float) -> None:
    autopilot.drain()
    autopilot.conn.mav.param_set_send(autopilot.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, name.encode(), value,
                                      mavlink.MAV_PARAM_TYPE_REAL32)
    echo = autopilot.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, what=f"{name} set")
    assert echo.param_value == pytest.approx(value)


@pytest.mark.parametrize("autopilot", [ARDUPLANE, "our_sitl"], indirect=True)
def test_the_wind_is_reported_from_where_it_comes_at_its_speed(autopilot):
    assert autopilot.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_WIND, 2e5) == ACCEPTED
    _set(autopilot, "SIM_WIND_DIR", 45.0)  # from the north-east
    _set(autopilot, "SIM_WIND_SPD", 6.0)
    try:
        winds = autopilot.collect(60.0, "WIND")[-10:]  # the firmware's is its estimate: let it settle
        assert winds
        for w in winds:
            assert abs((w.direction - 45.0 + 180.0) % 360.0 - 180.0) < 20.0, w
            assert w.speed == pytest.approx(6.0, abs=1.5), w
    finally:
        _set(autopilot, "SIM_WIND_SPD", 0.0)
