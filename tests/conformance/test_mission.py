"""The mission protocol on both autopilots, as ArduPlane 4.6.3 does it: uploads with home as
item 0, their truncation, errors and timeout, and the download of what was stored."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl.mission import CAPACITY
from tests.conformance.conftest import HOME
from tests.firmware import ARDUPLANE

BOTH = [ARDUPLANE, "our_sitl"]
AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1
HOME_LAT, HOME_LON, HOME_ALT = (float(v) for v in HOME.split(","))
REQUESTS = ("MISSION_REQUEST", "MISSION_REQUEST_INT")


def item(sysid: int, seq: int, north_deg: float, alt_m: float = 100.0, command: int = mavlink.MAV_CMD_NAV_WAYPOINT):
    return mavlink.MAVLink_mission_item_int_message(
        sysid, AUTOPILOT, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command, 0, 1, 0, 0, 0, 0,
        int(round((HOME_LAT + north_deg) * 1e7)), int(round(HOME_LON * 1e7)), alt_m, mavlink.MAV_MISSION_TYPE_MISSION)


def mission(sysid: int, n: int, step_deg: float = 0.001) -> list:
    """Item 0 somewhere else than home (10 degrees north), then n - 1 waypoints north of home."""
    return [item(sysid, 0, 10.0, 77.0)] + [item(sysid, k, step_deg * k) for k in range(1, n)]


def answer(autopilot, m):
    return m.get_type() in (*REQUESTS, "MISSION_ACK")


def upload(autopilot, items) -> tuple[list, int]:
    """MISSION_COUNT, then each item asked for: (the requests' types and sequence numbers, the MISSION_ACK)."""
    autopilot.drain()
    autopilot.conn.mav.mission_count_send(autopilot.sysid, AUTOPILOT, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    asked = []
    while True:
        m = autopilot.wait(lambda m: answer(autopilot, m), what="a mission request or ack")
        if m.get_type() == "MISSION_ACK":
            return asked, m.type
        asked.append((m.get_type(), m.seq))
        autopilot.conn.mav.send(items[m.seq])


def download(autopilot) -> list:
    autopilot.drain()
    autopilot.conn.mav.mission_request_list_send(autopilot.sysid, AUTOPILOT)
    count = autopilot.wait(lambda m: m.get_type() == "MISSION_COUNT", what="MISSION_COUNT").count
    out = []
    for seq in range(count):
        autopilot.conn.mav.mission_request_int_send(autopilot.sysid, AUTOPILOT, seq)
        out.append(autopilot.wait(lambda m: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq,
                                  what=f"MISSION_ITEM_INT {seq}"))
    autopilot.conn.mav.mission_ack_send(autopilot.sysid, AUTOPILOT, mavlink.MAV_MISSION_ACCEPTED)
    return out


def norths(items) -> list[int]:
    """Each waypoint's latitude after home's, in 1e-7 degrees from home."""
    return [m.x - int(round(HOME_LAT * 1e7)) for m in items[1:]]


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_upload_is_asked_for_item_by_item_with_mission_request_and_accepted(autopilot):
    asked, result = upload(autopilot, mission(autopilot.sysid, 4))
    assert asked == [("MISSION_REQUEST", k) for k in range(4)]
    assert result == mavlink.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_item_0_of_an_upload_is_discarded_and_home_served_in_its_place(autopilot):
    upload(autopilot, mission(autopilot.sysid, 3))
    home, *waypoints = download(autopilot)
    assert (home.frame, home.command) == (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT)
    assert (home.x, home.y) == pytest.approx((HOME_LAT * 1e7, HOME_LON * 1e7), abs=2)
    assert home.z == pytest.approx(HOME_ALT, abs=0.5)
    assert norths([home, *waypoints]) == [10_000, 20_000]
    assert [(m.frame, m.z) for m in waypoints] == [(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 100.0)] * 2


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_upload_of_home_alone_stores_a_mission_of_one_item(autopilot):
    upload(autopilot, mission(autopilot.sysid, 4))
    assert upload(autopilot, mission(autopilot.sysid, 1)) == ([("MISSION_REQUEST", 0)], mavlink.MAV_MISSION_ACCEPTED)
    assert len(download(autopilot)) == 1


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_count_of_0_clears_the_mission_at_once(autopilot):
    upload(autopilot, mission(autopilot.sysid, 4))
    assert upload(autopilot, []) == ([], mavlink.MAV_MISSION_ACCEPTED)
    assert download(autopilot) == []


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_clear_all_clears_the_mission(autopilot):
    upload(autopilot, mission(autopilot.sysid, 4))
    autopilot.conn.mav.mission_clear_all_send(autopilot.sysid, AUTOPILOT, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = autopilot.wait(lambda m: m.get_type() == "MISSION_ACK", what="MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert download(autopilot) == []


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_shorter_upload_leaves_nothing_of_the_longer_mission_before_it(autopilot):
    upload(autopilot, mission(autopilot.sysid, 5))
    upload(autopilot, mission(autopilot.sysid, 3, step_deg=0.002))
    assert norths(download(autopilot)) == [20_000, 40_000]


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_item_out_of_sequence_is_refused_and_the_same_item_asked_again(autopilot):
    items = mission(autopilot.sysid, 3)
    autopilot.drain()
    autopilot.conn.mav.mission_count_send(autopilot.sysid, AUTOPILOT, 3, mavlink.MAV_MISSION_TYPE_MISSION)
    first = autopilot.wait(lambda m: m.get_type() in REQUESTS, what="the request of item 0")
    autopilot.conn.mav.send(items[2])
    refusal = autopilot.wait(lambda m: m.get_type() == "MISSION_ACK", what="the refusal")
    again = autopilot.wait(lambda m: m.get_type() in REQUESTS, what="the request again")
    assert first.seq == 0 and refusal.type == mavlink.MAV_MISSION_INVALID_SEQUENCE and again.seq == 0
    for seq in range(3):  # the upload goes on
        autopilot.conn.mav.send(items[seq])
        done = autopilot.wait(lambda m: answer(autopilot, m) and (m.get_type() == "MISSION_ACK" or m.seq > seq),
                              what=f"what follows item {seq}")
    assert done.get_type() == "MISSION_ACK" and done.type == mavlink.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_unfinished_upload_is_asked_again_then_cancelled_keeping_what_was_written(autopilot):
    upload(autopilot, mission(autopilot.sysid, 4))  # items 1..3: 0.001, 0.002, 0.003 degrees north
    longer = mission(autopilot.sysid, 6, step_deg=-0.001)
    autopilot.drain()
    autopilot.conn.mav.mission_count_send(autopilot.sysid, AUTOPILOT, 6, mavlink.MAV_MISSION_TYPE_MISSION)
    asked = []
    while True:
        m = autopilot.wait(lambda m: answer(autopilot, m), sim_s=20.0, what="a request or the cancellation")
        if m.get_type() == "MISSION_ACK":
            break
        asked.append(m.seq)
        if m.seq < 3:
            autopilot.conn.mav.send(longer[m.seq])
    assert m.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert asked[:3] == [0, 1, 2] and set(asked[3:]) == {3} and len(asked) > 4
    assert norths(download(autopilot)) == [-10_000, -20_000, 30_000]


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_unknown_command_ends_the_upload_as_unsupported(autopilot):
    items = mission(autopilot.sysid, 2)
    items[1] = item(autopilot.sysid, 1, 0.001, command=9999)
    asked, result = upload(autopilot, items)
    assert [seq for _, seq in asked] == [0, 1] and result == mavlink.MAV_MISSION_UNSUPPORTED


@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_a_count_beyond_the_storage_is_refused_for_lack_of_space(autopilot):
    autopilot.drain()
    autopilot.conn.mav.mission_count_send(autopilot.sysid, AUTOPILOT, CAPACITY + 45, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = autopilot.wait(lambda m: m.get_type() == "MISSION_ACK", what="MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE


def _with(sysid: int, **fields):
    m = item(sysid, 1, 0.001)
    for name, value in fields.items():
        setattr(m, name, value)
    return m


REFUSED_ITEMS = {  # field values of item 1 -> what both autopilots answer
    "latitude_95": ({"x": 950_000_000}, mavlink.MAV_MISSION_INVALID_PARAM5_X),
    "longitude_-190": ({"y": -1_900_000_000}, mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    "altitude_nan": ({"z": float("nan")}, mavlink.MAV_MISSION_INVALID_PARAM7),
    "p1_nan": ({"param1": float("nan")}, mavlink.MAV_MISSION_INVALID_PARAM1),
    "local_frame": ({"frame": mavlink.MAV_FRAME_LOCAL_NED}, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
}


@pytest.mark.parametrize("case", sorted(REFUSED_ITEMS))
@pytest.mark.parametrize("autopilot", BOTH, indirect=True)
def test_an_item_out_of_range_or_not_finite_ends_the_upload_naming_its_field(autopilot, case):
    fields, expected = REFUSED_ITEMS[case]
    items = mission(autopilot.sysid, 3)
    items[1] = _with(autopilot.sysid, **fields)
    asked, result = upload(autopilot, items)
    assert [seq for _, seq in asked] == [0, 1] and result == expected
