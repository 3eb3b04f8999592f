"""The launcher's view of a swarm over real Zenoh sessions: truth, shared states, liveliness."""

from __future__ import annotations

import contextlib
import json
import mmap
import socket
import time

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.sitl.truth import TruthState
from sim_bridge.swarm.observer import RecordLog, SwarmObserver
from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.messages import (
    PeerState,
    alive_key,
    alive_prefix,
    area_state_key,
    encode_peer_state,
    state_key,
    truth_key,
)

SWARM = "obs"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(pred, what: str, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def swarm():
    with _observed() as pair:
        yield pair


@contextlib.contextmanager
def _observed(verifier=None):
    """An observer listening on loopback and a raw session (a stand-in swarm) connected to it."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    observer = SwarmObserver(ZenohSettings(mode="peer", listen=(endpoint,)), SWARM, verifier).open()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        yield observer, session
    finally:
        session.close()
        observer.close()


def _truth(sysid: int, t: float) -> TruthState:
    return TruthState(sysid, 15, True, t, -35.0, 149.0, 10.0 * t, 5.0, 584.0, 0.0, 1.5, 0.0, 12.0, 12.0, 12.0,
                      0.0, 0.0)


def _state(vid: int, seq: int) -> PeerState:
    return PeerState(vid, seq, float(seq), (1.0 * seq, 2.0), (3.0, 4.0), 0.5, 12.0)


def _put_until_heard(session, key: str, payload: bytes, heard) -> None:
    """Zenoh routes a put only once the two sessions have met: repeat until the observer has it."""
    deadline = time.monotonic() + 10.0
    while not heard():
        assert time.monotonic() < deadline, f"nothing heard on {key}"
        session.put(key, payload)
        time.sleep(0.05)


def test_truth_samples_are_kept_in_order_per_aircraft(swarm):
    observer, session = swarm
    _put_until_heard(session, truth_key(SWARM, 3), _truth(3, 0.0).encode(), lambda: observer.latest_truth(3))
    session.put(truth_key(SWARM, 3), _truth(3, 1.0).encode())
    session.put(truth_key(SWARM, 4), _truth(4, 1.0).encode())
    _wait(lambda: observer.latest_truth(4), "truth of aircraft 4")
    assert observer.latest_truth(3).sim_time_s == 1.0
    assert [s.sim_time_s for s in observer.truth()[3]][-2:] == [0.0, 1.0]


def test_states_are_heard_with_and_without_area_cells(swarm):
    observer, session = swarm
    _put_until_heard(session, state_key(SWARM, 2), encode_peer_state(_state(2, 1)), lambda: observer.latest_state(2))
    session.put(area_state_key(SWARM, (-1, 3), 5), encode_peer_state(_state(5, 7)))
    assert _wait(lambda: observer.latest_state(5), "a state keyed by its area cell") == _state(5, 7)
    assert observer.states()[2][-1] == _state(2, 1)


def test_an_observer_with_a_verifier_records_only_states_signed_by_their_vehicle():
    from swarm_agent.security.keys import Roster, VehicleKey
    from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier

    keys = {vid: VehicleKey(vid, bytes([vid]) * 32) for vid in (2, 3)}
    verifier = PeerVerifier(Roster({vid: k.public_key for vid, k in keys.items()}), SWARM, 2.0, 4)
    genuine, other_key = PeerSigner(keys[2], SWARM), PeerSigner(keys[3], SWARM)
    key = state_key(SWARM, 2)
    with _observed(verifier) as (observer, session):
        _put_until_heard(session, key, genuine.sign(encode_peer_state(_state(2, 1))), lambda: observer.latest_state(2))
        session.put(key, other_key.sign(encode_peer_state(_state(2, 2))))  # forged: another vehicle's key
        session.put(key, encode_peer_state(_state(2, 3)))  # unsigned
        session.put(key, genuine.sign(encode_peer_state(_state(2, 4))))
        _wait(lambda: observer.latest_state(2).seq == 4, "the last genuine state")
        assert {s.seq for s in observer.states()[2]} == {1, 4}  # the first, perhaps put more than once
        assert observer.dropped["bad_signature"] == 1 and observer.dropped["unsigned"] == 1


def test_an_observer_without_a_verifier_records_signed_states_unchecked(swarm):
    from swarm_agent.security.keys import VehicleKey
    from swarm_agent.security.peer_auth import PeerSigner

    observer, session = swarm
    signed = PeerSigner(VehicleKey(2, b"\x02" * 32), SWARM).sign(encode_peer_state(_state(2, 1)))
    _put_until_heard(session, state_key(SWARM, 2), signed, lambda: observer.latest_state(2))
    assert observer.states()[2][-1] == _state(2, 1) and not observer.dropped


def test_undecodable_truth_and_states_are_counted_and_dropped(swarm):
    observer, session = swarm
    _put_until_heard(session, state_key(SWARM, 2), encode_peer_state(_state(2, 1)), lambda: observer.latest_state(2))
    session.put(truth_key(SWARM, 3), b"\x09short")
    session.put(state_key(SWARM, 2), b"XXXX" + encode_peer_state(_state(2, 2))[4:])
    def dropped():
        observer.truth(), observer.states()  # readers decode what arrived
        return observer.dropped["truth"] and observer.dropped["magic"]

    _wait(dropped, "both drops counted")
    assert observer.latest_truth(3) is None
    assert observer.latest_state(2) == _state(2, 1)


def test_liveliness_tokens_come_and_go(swarm):
    observer, session = swarm
    token = session.liveliness().declare_token(alive_key(SWARM, 6))
    _wait(lambda: 6 in observer.alive(), "vehicle 6 alive")
    token.undeclare()
    _wait(lambda: 6 not in observer.alive(), "vehicle 6 gone")


def test_a_liveliness_token_that_names_no_vehicle_is_counted(swarm):
    observer, session = swarm
    token = session.liveliness().declare_token(f"{alive_prefix(SWARM)}nine")
    try:
        _wait(lambda: observer.dropped["alive_key"], "the bad token counted")
        assert observer.alive() == frozenset()
    finally:
        token.undeclare()


def test_every_truth_sample_is_kept_and_read_back_as_it_came():
    observer = SwarmObserver(ZenohSettings(), SWARM)  # add_truth needs no session
    samples = [_truth(3, 0.05 * k) for k in range(2000)]
    for s in samples:
        observer.add_truth(s)
    assert observer.truth_of(3) == samples and observer.truth() == {3: samples}
    assert observer.latest_truth(3) == samples[-1] and observer.truth_of(4) == []


def test_an_aircrafts_truth_log_reads_back_at_once_as_its_samples():
    observer = SwarmObserver(ZenohSettings(), SWARM)
    samples = [_truth(3, 0.05 * k) for k in range(30000)]  # more than one block of the log
    for s in samples:
        observer.add_truth(s)
    records = observer.truth_records_of(3)
    assert records["sim_time_s"].tolist() == [s.sim_time_s for s in samples]
    assert records["east_m"].tolist() == [s.east_m for s in samples]
    assert len(observer.truth_records_of(4)) == 0


def test_truth_heard_in_one_batch_is_logged_whole_and_only_its_latest_decoded(swarm):
    observer, session = swarm
    _put_until_heard(session, truth_key(SWARM, 3), _truth(3, 0.0).encode(), lambda: observer.latest_truth(3))
    for k in range(1, 50):
        session.put(truth_key(SWARM, 3), _truth(3, float(k)).encode())
    session.put(truth_key(SWARM, 3), b"\x02" + bytes(79))
    _wait(lambda: observer.latest_truth(3) and observer.dropped["truth"], "the bad sample counted")  # counted as read
    assert observer.latest_truth(3) == _truth(3, 49.0)
    assert observer.truth_records_of(3)["sim_time_s"][-50:].tolist() == [float(k) for k in range(50)]


def test_an_observer_without_history_keeps_only_the_latest():
    observer = SwarmObserver(ZenohSettings(), SWARM, history=False)
    for k in range(3):
        observer.add_truth(_truth(3, float(k)))
    assert observer.truth_of(3) == [] and observer.latest_truth(3) == _truth(3, 2.0)


@given(st.lists(st.binary(min_size=5, max_size=5), max_size=40), st.integers(5, 35))
def test_a_record_log_gives_back_every_record_in_order_across_its_blocks(records, block_bytes):
    log = RecordLog(5, block_bytes)
    for r in records:
        log.append(r)
    assert log.records() == records and len(log) == len(records)


def test_a_record_log_is_resident_a_page_at_a_time_as_it_is_written():
    page = mmap.PAGESIZE
    log = RecordLog(80, 1 << 20)
    assert log.resident_bytes() == 0
    log.append(bytes(80))
    assert log.resident_bytes() == page
    for _ in range(page // 80):
        log.append(bytes(80))
    assert log.resident_bytes() == 2 * page
    block = 80 * ((1 << 20) // 80)
    for _ in range(block // 80 - len(log) + 1):
        log.append(bytes(80))
    assert log.resident_bytes() == block + page


def test_a_record_of_the_wrong_size_is_refused_and_the_log_is_unchanged():
    log = RecordLog(80)
    log.append(bytes(80))
    with pytest.raises(ValueError, match="79 bytes"):
        log.append(bytes(79))
    assert log.records() == [bytes(80)]
