"""Our SITL's mission upload where the firmware gives no answer to copy (the rest is in
tests/conformance/test_mission.py, run on both)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink


def test_a_mission_item_of_latitude_nan_is_refused_as_out_of_range(sitl):
    """ArduPlane's SITL build aborts on it (a floating-point exception); a flight controller
    must not be taken down by a ground station's bad item, so ours refuses it."""
    _, c = sitl
    c.mav.mission_count_send(c.sysid, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION)
    for seq, lat in ((0, -35.36), (1, float("nan"))):
        c.recv_type("MISSION_REQUEST", pred=lambda m: m.seq == seq)
        c.mav.mission_item_send(c.sysid, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_WAYPOINT,
                                0, 1, 0, 0, 0, 0, lat, 149.16, 100, mavlink.MAV_MISSION_TYPE_MISSION)
    assert c.recv_type("MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_PARAM5_X
    c.mav.mission_request_list_send(c.sysid, 1)
    assert c.recv_type("MISSION_COUNT").count == 1  # home, written before the refusal
