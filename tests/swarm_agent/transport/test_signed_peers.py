"""PeerLink with signed states over real Zenoh sessions on loopback: what a receiver that checks
signatures takes, and how it counts what it refuses."""

from __future__ import annotations

import socket
import time

import pytest
import zenoh

from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import PeerState, encode_peer_state, state_key
from swarm_agent.security.keys import Roster, VehicleKey
from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier
from swarm_agent.transport.peers import PeerLink

SWARM = "signed"
KEYS = {vid: VehicleKey(vid, bytes([vid]) * 32) for vid in (1, 2, 3)}
ROSTER = Roster({vid: k.public_key for vid, k in KEYS.items()})
WINDOW_S = 60.0  # wide: the tests pick their states' times
PATIENT = {"transport/link/tx/queue/congestion_control/drop/wait_before_drop": 50_000}  # us, as test_peers.py


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _state(vid: int, seq: int) -> PeerState:
    return PeerState(vid, seq, 100.0 + seq, (float(seq), float(vid)), (seq + 5.0, float(vid)), 0.5, 20.0)


def _poll_until(link: PeerLink, now_s: float, want: int, timeout_s: float = 5.0) -> list[PeerState]:
    got: list[PeerState] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < deadline:
        got += [s for s, _ in link.poll(now_s)]
        time.sleep(0.005)
    return got


@pytest.fixture
def mesh():
    """Signed links (the first listens, the others connect) and raw sessions for forgeries."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    opened, sessions = [], []

    def link(vid: int, signed: bool = True) -> PeerLink:
        settings = ZenohSettings(**({"connect": [endpoint]} if opened else {"listen": [endpoint]}), extra_json5=PATIENT)
        auth = {"signer": PeerSigner(KEYS[vid], SWARM), "verifier": PeerVerifier(ROSTER, SWARM, WINDOW_S, 32)} if signed else {}
        made = PeerLink(settings, SWARM, vid, **auth)
        opened.append(made)
        return made.open()

    def raw() -> zenoh.Session:
        s = zenoh.open(build_zenoh_config(ZenohSettings(connect=[endpoint], extra_json5=PATIENT)))
        sessions.append(s)
        return s

    link.raw = raw
    try:
        yield link
    finally:
        for s in sessions:
            s.close()
        for made in reversed(opened):
            made.close()


def _until_heard(receiver: PeerLink, send, now_s: float) -> None:
    """Send until the receiver's subscription is known to the sender (Zenoh declares are asynchronous)."""
    deadline = time.monotonic() + 5.0
    while not _poll_until(receiver, now_s, 1, timeout_s=0.1):
        assert time.monotonic() < deadline, "the receiver never heard the sender"
        send()


def test_signed_states_between_two_vehicles_are_delivered(mesh):
    a, b = mesh(1), mesh(2)
    seq = iter(range(1, 1000))
    _until_heard(a, lambda: b.publish(_state(2, next(seq))), 100.0)
    b.publish(state := _state(2, 500))
    assert state in _poll_until(a, 600.0, 1)
    assert a.stats()["dropped"]["bad_signature"] == 0
    assert a.stats()["authenticated"] is True


def test_an_unsigned_sender_is_dropped_as_unsigned(mesh):
    a, b = mesh(1), mesh(2, signed=False)
    seq = iter(range(1, 1000))
    deadline = time.monotonic() + 5.0
    while a.stats()["dropped"]["unsigned"] == 0:
        assert time.monotonic() < deadline
        b.publish(_state(2, next(seq)))
        assert _poll_until(a, 100.0, 1, timeout_s=0.05) == []
    assert a.stats()["delivered"] == 0


@pytest.mark.parametrize("forge, reason", [
    (lambda body: PeerSigner(KEYS[3], SWARM).sign(body), "bad_signature"),  # another vehicle's key
    (lambda body: PeerSigner(VehicleKey(2, b"\xee" * 32), SWARM).sign(body), "bad_signature"),  # a key of its own
    (lambda body: PeerSigner(KEYS[2], "elsewhere").sign(body), "bad_signature"),  # the right key, another swarm
    (lambda body: body + bytes(64), "bad_signature"),  # a signature of zeros
])
def test_a_forged_state_from_a_rogue_session_is_counted_and_never_delivered(mesh, forge, reason):
    a, b = mesh(1), mesh(2)
    rogue = mesh.raw()
    seq = iter(range(1, 1000))
    _until_heard(a, lambda: b.publish(_state(2, next(seq))), 100.0)
    def judged():  # a drain verifies each forgery, or as many as its budget allows, newest first
        dropped = a.stats()["dropped"]
        return dropped[reason], dropped["verify_budget"]

    before = judged()
    for s in range(800, 810):
        rogue.put(state_key(SWARM, 2), forge(encode_peer_state(_state(2, s))))
    delivered, deadline = [], time.monotonic() + 5.0
    while sum(judged()) - sum(before) < 10 and time.monotonic() < deadline:
        delivered += _poll_until(a, 905.0, 1, timeout_s=0.01)
    refused, untried = (now - then for now, then in zip(judged(), before))
    assert refused + untried == 10 and refused >= 1
    b.publish(genuine := _state(2, 810))
    while genuine not in delivered and time.monotonic() < deadline + 5.0:
        delivered += _poll_until(a, 905.0, 1, timeout_s=0.05)
    assert genuine in delivered and not [s for s in delivered if 800 <= s.seq < 810]


def test_a_recorded_state_sent_again_is_dropped_as_replayed(mesh):
    a, b = mesh(1), mesh(2)
    rogue = mesh.raw()
    seq = iter(range(1, 1000))
    _until_heard(a, lambda: b.publish(_state(2, next(seq))), 100.0)
    recorded = PeerSigner(KEYS[2], SWARM).sign(encode_peer_state(_state(2, 700)))
    rogue.put(state_key(SWARM, 2), recorded)
    assert [s.seq for s in _poll_until(a, 800.0, 1)] == [700]
    rogue.put(state_key(SWARM, 2), recorded)
    b.publish(_state(2, 701))
    assert [s.seq for s in _poll_until(a, 801.0, 1)] == [701]
    assert a.stats()["dropped"]["replayed"] == 1
