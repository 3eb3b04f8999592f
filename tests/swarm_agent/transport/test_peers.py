"""PeerLink over real Zenoh sessions on loopback (explicit TCP endpoints, no multicast)."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from hypothesis import example, given
from hypothesis import strategies as st

from swarm_agent.messages import PeerState, area_cell, area_state_key, encode_peer_state, state_key
from swarm_agent.transport.peers import DROP_REASONS, PeerLink, cells_around
from tests.swarm_agent.transport.peer_echo import report_of
from swarm_agent.config.zenoh_settings import (ZenohSettings, ZenohSettingsError, build_zenoh_config,
                                      load_zenoh_settings)

ROOT = Path(__file__).resolve().parents[3]
SWARM = "t"
# Congestion control DROP gives up on a put after wait_before_drop (1 ms by default) when the
# transmit queue is busy, which happens to back-to-back test bursts on a loaded machine; the
# tests check delivery and counting, so they give the queue more time.
PATIENT = {"transport/link/tx/queue/congestion_control/drop/wait_before_drop": 50_000}  # us


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _state(vid: int, seq: int, x: float = 0.0) -> PeerState:
    return PeerState(vid, seq, 100.0 + seq, (x + seq, float(vid)), (x + seq + 5.0, float(vid)), 0.5, 20.0)


def _wait(predicate, timeout_s: float = 5.0, step_s: float = 0.005):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    return predicate()


@pytest.fixture
def links():
    """Factory for PeerLinks: the first listens on a fresh port, the others connect to it."""
    opened: list[PeerLink] = []
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"

    def make(vehicle_id: int, *, swarm: str = SWARM, accept=None, inbox_size: int = 1024,
             area_cell_m: float = 0.0, session=None, extra_json5: dict | None = None) -> PeerLink:
        extra = {**PATIENT, **(extra_json5 or {})}
        if opened:
            settings = ZenohSettings(connect=[endpoint], extra_json5=extra)
        else:
            settings = ZenohSettings(listen=[endpoint], extra_json5=extra)
        link = PeerLink(None if session else settings, swarm, vehicle_id, accept=accept, inbox_size=inbox_size,
                        area_cell_m=area_cell_m, session=session)
        opened.append(link)
        return link.open()

    make.endpoint = endpoint
    try:
        yield make
    finally:
        for link in reversed(opened):
            link.close()


@pytest.fixture
def raw_session(links):
    """A plain Zenoh session in the same mesh, for publishing arbitrary bytes."""
    sessions = []

    def make():
        conf = build_zenoh_config(ZenohSettings(connect=[links.endpoint], extra_json5=PATIENT))
        s = zenoh.open(conf)
        sessions.append(s)
        return s

    try:
        yield make
    finally:
        for s in sessions:
            s.close()


# -- settings ---------------------------------------------------------------------------------


def test_example_settings_files_load():
    peer = load_zenoh_settings(ROOT / "config/zenoh/peer-loopback.toml")
    assert peer.mode == "peer" and peer.listen and not peer.gossip
    client = load_zenoh_settings(ROOT / "config/zenoh/client-router.toml")
    assert client.mode == "client" and client.connect and not client.listen
    for s in (peer, client):
        conf = build_zenoh_config(s)
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
        assert json.loads(conf.get_json("transport/link/tx/lease")) == 4000


@pytest.mark.parametrize("kwargs, field", [
    ({"mode": "router"}, "mode"),
    ({"listen": ["tcp/127.0.0.1"]}, "listen[0]"),
    ({"connect": ["127.0.0.1:7447"]}, "connect[0]"),
    ({"connect": "tcp/127.0.0.1:7447"}, "connect"),
    ({"mode": "client"}, "connect"),
    ({"gossip": "yes"}, "gossip"),
    ({"extra_json5": {"scouting/multicast/enabled": True}}, "extra_json5['scouting/multicast/enabled']"),
])
def test_invalid_settings_name_the_field(kwargs, field):
    with pytest.raises(ZenohSettingsError) as err:
        ZenohSettings(**kwargs)
    assert err.value.field == field
    assert repr(field) in str(err.value)


def test_a_client_retries_its_router_after_100_ms_unless_told_otherwise():
    import json

    from swarm_agent.config.zenoh_settings import CLIENT_RETRY, build_zenoh_config

    client = ZenohSettings(mode="client", connect=["tcp/127.0.0.1:7447"])
    assert json.loads(build_zenoh_config(client).get_json("connect/retry"))["period_init_ms"] == 100
    assert CLIENT_RETRY["period_max_ms"] == 1000
    slower = ZenohSettings(mode="client", connect=["tcp/127.0.0.1:7447"],
                           extra_json5={"connect/retry": {"period_init_ms": 2000}})
    assert json.loads(build_zenoh_config(slower).get_json("connect/retry"))["period_init_ms"] == 2000
    assert json.loads(build_zenoh_config(ZenohSettings()).get_json("connect/retry")) is None  # a peer: Zenoh's


def test_settings_file_unknown_key(tmp_path):
    path = tmp_path / "z.json"
    path.write_text(json.dumps({"mode": "peer", "lisen": ["tcp/127.0.0.1:7447"]}))
    with pytest.raises(ZenohSettingsError) as err:
        load_zenoh_settings(path)
    assert err.value.field == "lisen"


# -- two links in one process -----------------------------------------------------------------


def test_a_full_inbox_keeps_the_newest_states_and_counts_the_missed_ones(links):
    a, b = links(1, inbox_size=4), links(2)
    assert a.wait_for_peers([2], 5.0) and b.wait_for_peers([1], 5.0)
    b.publish(_state(2, 1))
    assert [s.seq for s, _ in _wait(a.poll)] == [1]
    for seq in range(2, 12):  # 10 states while the agent does not poll
        b.publish(_state(2, seq))
    time.sleep(0.3)
    got = [s.seq for s, _ in a.poll()]
    assert got == [8, 9, 10, 11]
    assert a.stats()["missed"] == 6



def test_exchange_states_and_liveliness(links):
    a, b = links(1), links(2)
    assert a.wait_for_peers([2], 5.0) and b.wait_for_peers([1], 5.0)
    assert a.alive_peers() == {2} and b.alive_peers() == {1}
    assert ("joined", 2) in a.events() and ("joined", 1) in b.events()

    sent = [_state(2, seq) for seq in range(1, 21)]
    for s in sent:
        b.publish(s)
    a.publish(_state(1, 1))
    got: list[tuple[PeerState, float]] = []
    first_poll = time.monotonic()
    _wait(lambda: got.extend(a.poll()) or len(got) >= 20)
    assert [s for s, _ in got] == sent  # decoded exactly, in order
    times = [t for _, t in got]
    assert times == sorted(times) and first_poll <= times[0] and times[-1] <= time.monotonic()  # drained, monotonic
    back = _wait(b.poll)
    assert [s for s, _ in back] == [_state(1, 1)]
    assert a.stats()["delivered"] == 20 and a.stats()["published"] == 1
    assert sum(a.stats()["dropped"].values()) == 0


def test_departure_seen_within_a_second(links):
    # leases far longer than the wait: a departure seen is b's close, never its lease running out
    lease = {"transport/link/tx/lease": 600_000}  # ms
    a, b = links(1, extra_json5=lease), links(2, extra_json5=lease)
    assert a.wait_for_peers([2], 5.0)
    a.events()
    b.close()
    events = []
    assert _wait(lambda: events.extend(a.events()) or ("departed", 2) in events, timeout_s=10.0)
    assert 2 not in a.alive_peers()
    b.close()  # idempotent


def test_bad_payloads_counted_by_reason(links, raw_session):
    a = links(1)
    s = raw_session()
    sentinel_seq = iter(range(1, 10_000))

    def put_sentinel_and_wait(timeout_s=2.0):
        """A valid state from vehicle 9 after each case: once it arrives, the case has too."""
        seq = next(sentinel_seq)
        s.put(state_key(SWARM, 9), encode_peer_state(_state(9, seq)))
        got = _wait(lambda: [st for st, _ in a.poll()], timeout_s=timeout_s)
        return [st.seq for st in got]

    # warm-up: the raw session may not know the subscriber yet
    deadline = time.monotonic() + 5.0
    while not put_sentinel_and_wait(0.1):
        assert time.monotonic() < deadline

    good = encode_peer_state(_state(5, 1))
    nan = encode_peer_state(PeerState(5, 1, 1.0, (math.nan, 0.0), (0.0, 0.0), 0.0, 20.0))
    cases = [
        ("random", state_key(SWARM, 5), os.urandom(33), "size"),
        ("truncated", state_key(SWARM, 5), good[:40], "size"),
        ("oversized", state_key(SWARM, 5), good * 200, "size"),
        ("wrong magic", state_key(SWARM, 5), b"XXXX" + good[4:], "magic"),
        ("wrong version", state_key(SWARM, 5), good[:4] + bytes([99]) + good[5:], "version"),
        ("NaN", state_key(SWARM, 5), nan, "non_finite"),
        ("id not the key's", state_key(SWARM, 6), good, "id_mismatch"),
        ("our own id", state_key(SWARM, 1), encode_peer_state(_state(1, 1)), "own_id"),
        ("key not an id", f"swarm/{SWARM}/state/five", good, "key"),
    ]
    for name, key, payload, reason in cases:
        before = a.stats()["dropped"]
        s.put(key, payload)
        delivered = put_sentinel_and_wait()
        assert len(delivered) == 1, name  # only the sentinel, never the bad payload
        after = a.stats()["dropped"]
        delta = {r: after[r] - before[r] for r in DROP_REASONS if after[r] != before[r]}
        assert delta == {reason: 1}, name


def test_other_swarm_never_arrives(links, raw_session):
    a = links(1)
    other = links(3, swarm="other")  # same mesh, other swarm
    s = raw_session()
    deadline = time.monotonic() + 5.0
    got = []
    while not got:  # warm-up with our own swarm's key
        assert time.monotonic() < deadline
        s.put(state_key(SWARM, 9), encode_peer_state(_state(9, 1)))
        got = _wait(a.poll, timeout_s=0.1)
    before = a.stats()["received"]
    for seq in range(1, 11):
        s.put(state_key("other", 9), encode_peer_state(_state(9, seq + 1)))
        other.publish(_state(3, seq))
    s.put(state_key(SWARM, 9), encode_peer_state(_state(9, 100)))
    got = _wait(a.poll, timeout_s=2.0)
    assert [st.seq for st, _ in got] == [100]
    assert a.stats()["received"] == before + 1
    assert 3 not in a.alive_peers()


def test_accept_rejections_counted_as_radio(links):
    seen = []

    def radio(state: PeerState) -> bool:
        seen.append(state.seq)
        return state.seq % 2 == 0

    a, b = links(1, accept=radio), links(2)
    assert b.wait_for_peers([1], 5.0)
    for seq in range(1, 11):
        b.publish(_state(2, seq))
    got = []
    _wait(lambda: got.extend(a.poll()) or len(seen) >= 10)
    assert [s.seq for s, _ in got] == [2, 4, 6, 8, 10]
    assert a.stats()["dropped"]["radio"] == 5


def test_publish_guards(links):
    a = links(1)
    with pytest.raises(ValueError):
        a.publish(_state(2, 1))  # not our vehicle
    a.close()
    with pytest.raises(RuntimeError):
        a.publish(_state(1, 1))
    assert a.poll() == [] and not a.wait_for_peers([2], 0.05)


# -- two processes ----------------------------------------------------------------------------


def _helper(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "tests" / "swarm_agent" / "transport" / "peer_echo.py"), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_cross_process_delivery(links):
    a = links(1)
    proc = _helper("--connect", links.endpoint, "--swarm", SWARM, "--id", "7", "--peer", "1", "--count", "30")
    try:
        assert a.wait_for_peers([7], 10.0), proc.stderr.read() if proc.poll() is not None else "no token"
        got: list[PeerState] = []
        seq = 0
        deadline = time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            seq += 1
            a.publish(_state(1, seq))
            got += [s for s, _ in a.poll()]
            time.sleep(0.005)
        out, err = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    report = report_of(out)
    assert report["heard"] and report["joined"] == [1]  # it heard us
    got += [s for s, _ in a.poll()]
    assert [s.seq for s in got] == list(range(1, 31))  # we heard all of it, in order
    assert got[-1] == PeerState(7, 30, got[-1].time_s, (30.0, 7.0), (31.0, 7.0), 0.0, 20.0)
    assert _wait(lambda: 7 not in a.alive_peers(), timeout_s=2.0)


def test_unclosed_link_does_not_hang_exit(links):
    links(1)
    proc = _helper("--connect", links.endpoint, "--swarm", SWARM, "--id", "8", "--peer", "1", "--leave-open")
    try:
        out, err = proc.communicate(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail("interpreter hung at exit with an open PeerLink")
    assert proc.returncode == 0, err
    assert report_of(out) == {"open": True}


# --- area cells -------------------------------------------------------------------------------

CELL_M = 1000.0


def _at(vid: int, seq: int, east_m: float, north_m: float) -> PeerState:
    return PeerState(vid, seq, float(seq), (east_m, north_m), (east_m, north_m), 0.0, 20.0)


_coordinate = st.floats(-1e5, 1e5, allow_nan=False)


# Closer than one side by more than rounding: a point just below a cell boundary plus exactly one
# side can round onto the next boundary but one (-2.2e-309 + 10.0 == 10.0). The cells' margin
# over the radio range is metres (check_peer_area_cells), so that edge is never in range.
@given(_coordinate, _coordinate, st.floats(0, 1 - 1e-9), st.floats(-math.pi, math.pi), st.floats(10.0, 5000.0))
@example(-2.225073858507203e-309, 0.0, 1 - 1e-9, 0.0, 10.0)
def test_a_point_within_one_side_lies_in_the_nine_cells_around_ours(east, north, fraction, bearing, side):
    distance = fraction * side
    other = (east + distance * math.cos(bearing), north + distance * math.sin(bearing))
    assert area_cell(other, side) in cells_around(area_cell((east, north), side))


def test_area_cells_are_floored_so_negative_coordinates_do_not_share_cell_zero():
    assert area_cell((0.0, 0.0), CELL_M) == (0, 0)
    assert area_cell((-0.1, 999.9), CELL_M) == (-1, 0)
    assert area_cell((2500.0, -1000.0), CELL_M) == (2, -1)
    assert area_state_key("s", (2, -1), 7) == "swarm/s/state/2_-1/7"


def _until_heard(receiver: PeerLink, sender: PeerLink, vid: int, where, timeout_s: float = 5.0) -> list[PeerState]:
    """Publish from both until ``receiver`` hears ``sender`` (declarations take a moment to spread)."""
    deadline = time.monotonic() + timeout_s
    seq = 0
    while time.monotonic() < deadline:
        seq += 1
        sender.publish(_at(vid, seq, *where))
        got = [s for s, _ in _wait(receiver.poll, timeout_s=0.05)]
        if got:
            return got
    return []


def test_area_cells_deliver_a_peer_in_a_neighbouring_cell(links):
    a, b = links(1, area_cell_m=CELL_M), links(2, area_cell_m=CELL_M)
    assert a.wait_for_peers([2], 5.0)
    a.publish(_at(1, 1, 100.0, 100.0))  # cell (0, 0): a now listens to (-1..1, -1..1)
    got = _until_heard(a, b, 2, (-900.0, 1900.0))  # cell (-1, 1)
    assert got and got[-1].position_m == (-900.0, 1900.0)


def test_area_cells_never_deliver_a_peer_two_cells_away(links):
    a = links(1, area_cell_m=CELL_M)
    far, near = links(2, area_cell_m=CELL_M), links(3, area_cell_m=CELL_M)
    assert a.wait_for_peers([2, 3], 5.0)
    a.publish(_at(1, 1, 100.0, 100.0))
    assert _until_heard(a, near, 3, (900.0, 900.0))
    before = a.stats()["received"]
    for seq in range(100, 120):
        far.publish(_at(2, seq, 2100.0, 100.0))  # cell (2, 0)
        near.publish(_at(3, seq, 900.0, 900.0))  # the sentinel: once its last state is in, so is far's
    got = []
    assert _wait(lambda: got.extend(s for s, _ in a.poll()) or any(s.seq == 119 for s in got))
    assert {s.vehicle_id for s in got} == {3}
    assert a.stats()["received"] - before == len(got)  # far's states never reached a's inbox


def test_area_cells_follow_the_receiver_as_it_moves(links):
    a, b = links(1, area_cell_m=CELL_M), links(2, area_cell_m=CELL_M)
    assert a.wait_for_peers([2], 5.0)
    a.publish(_at(1, 1, 100.0, 100.0))
    b.publish(_at(2, 1, 3500.0, 100.0))  # cell (3, 0): out of a's cells
    # the sentinel: b again, now in a's cells, on the same link: what b sent before is in by then
    heard = _until_heard(a, b, 2, (900.0, 100.0))
    assert heard and {s.position_m for s in heard} == {(900.0, 100.0)}
    a.publish(_at(1, 2, 2500.0, 100.0))  # a moves to (2, 0): b's cell is now next to it
    assert _until_heard(a, b, 2, (3500.0, 100.0))
    assert a.stats()["dropped"] == dict.fromkeys(DROP_REASONS, 0)


def test_area_cells_off_and_on_do_not_mix(links, raw_session):
    """A swarm uses cells everywhere or nowhere: the keys differ, so the two never meet."""
    a = links(1)
    session = raw_session()  # b's, so that the sentinel below takes the same link as b's states
    b = links(2, area_cell_m=CELL_M, session=session)
    assert a.wait_for_peers([2], 5.0)
    for seq in range(1, 20):
        b.publish(_at(2, seq, 0.0, 0.0))
    # the sentinel: a state under the key without a cell, put after b's on b's session
    seqs = iter(range(100, 10_000))
    deadline = time.monotonic() + 5.0
    got = []
    while not got:
        assert time.monotonic() < deadline, "the sentinel never arrived"
        session.put(state_key(SWARM, 2), encode_peer_state(_at(2, next(seqs), 0.0, 0.0)))
        got = [s for s, _ in _wait(a.poll, timeout_s=0.05)]
    assert all(s.seq >= 100 for s in got)  # only sentinels: b's states under a cell never came


@pytest.mark.parametrize("bad", [-1.0, math.inf, math.nan, True, "1000"])
def test_area_cell_side_must_be_zero_or_a_positive_distance(bad):
    with pytest.raises(ValueError, match="area_cell_m"):
        PeerLink(ZenohSettings(), SWARM, 1, area_cell_m=bad)
