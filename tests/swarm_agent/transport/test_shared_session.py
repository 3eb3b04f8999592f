"""PeerLinks of several agents on one Zenoh session (swarm-sim run --agents-per-process K)."""

from __future__ import annotations

import pytest

from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.messages import PeerState, encode_peer_state, state_key
from swarm_agent.security.keys import generate_keys, load_vehicle_key
from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier
from swarm_agent.transport.peers import PeerLink, open_session
from tests.swarm_agent.transport.test_peers import _free_port, _wait

SWARM = "t"


def _state(vid: int, seq: int) -> PeerState:
    return PeerState(vid, seq, 100.0 + seq, (float(seq), float(vid)), (seq + 5.0, float(vid)), 0.5, 20.0)


def _drain_until(link: PeerLink, count: int, now_s: float | None = None) -> list[PeerState]:
    got: list[PeerState] = []
    _wait(lambda: got.extend(s for s, _ in link.poll(now_s)) or len(got) >= count)
    return got


@pytest.fixture
def endpoint():
    return f"tcp/127.0.0.1:{_free_port()}"


@pytest.fixture
def shared(endpoint):
    session = open_session(ZenohSettings(listen=[endpoint]))
    links: list[PeerLink] = []

    def link(vehicle_id: int, **kwargs) -> PeerLink:
        made = PeerLink(None, SWARM, vehicle_id, session=session, **kwargs).open()
        links.append(made)
        return made

    link.session = session
    yield link
    for made in links:
        made.close()
    session.close()


def test_a_link_takes_either_settings_or_a_shared_session(shared):
    with pytest.raises(TypeError, match="either"):
        PeerLink(ZenohSettings(), SWARM, 1, session=shared.session)
    with pytest.raises(TypeError, match="either"):
        PeerLink(None, SWARM, 1)


def test_agents_on_one_session_hear_each_other(shared):
    a, b = shared(1), shared(2)
    a.publish(_state(1, 1))
    assert [s.vehicle_id for s in _drain_until(b, 1)] == [1]


def test_a_link_sets_its_own_echo_aside_without_counting_a_drop(shared):
    a, b = shared(1), shared(2)
    for seq in range(1, 4):
        a.publish(_state(1, seq))
    _drain_until(b, 3)
    assert _wait(lambda: a.poll() == [] and a.stats()["echoed"] == 3)
    assert sum(a.stats()["dropped"].values()) == 0


def test_another_state_under_a_links_own_id_is_still_dropped(shared):
    a = shared(1)
    forged = encode_peer_state(_state(1, 99))
    shared.session.put(state_key(SWARM, 1), forged)
    assert _wait(lambda: a.poll() == [] and a.stats()["dropped"]["own_id"] == 1)
    assert a.stats()["echoed"] == 0


def test_closing_one_link_leaves_the_session_to_the_others(shared):
    a, b, c = shared(1), shared(2), shared(3)
    a.close()
    b.publish(_state(2, 1))
    assert [s.vehicle_id for s in _drain_until(c, 1)] == [2]


def test_agents_on_a_shared_session_and_on_one_of_their_own_hear_each_other(shared, endpoint):
    a = shared(1)
    with PeerLink(ZenohSettings(connect=[endpoint]), SWARM, 7) as remote:
        assert remote.wait_for_peers([1], 5.0) and a.wait_for_peers([7], 5.0)
        a.publish(_state(1, 1))
        remote.publish(_state(7, 1))
        assert [s.vehicle_id for s in _drain_until(remote, 1)] == [1]
        assert [s.vehicle_id for s in _drain_until(a, 1)] == [7]


def test_a_link_sees_its_neighbours_token_on_the_same_session_come_and_go(shared):
    a, b = shared(1), shared(2)
    assert a.wait_for_peers([2], 5.0)
    b.close()
    assert _wait(lambda: 2 not in a.alive_peers())
    assert ("departed", 2) in a.events()


def test_signed_states_verify_between_agents_of_one_session(shared, tmp_path):
    roster = generate_keys([1, 2], tmp_path)
    a = shared(1, signer=PeerSigner(load_vehicle_key(tmp_path / "vehicle-1.key", 1), SWARM))
    b = shared(2, verifier=PeerVerifier(roster, SWARM, 2.0, 4))
    a.publish(_state(1, 1))
    got = _drain_until(b, 1, now_s=101.0)
    assert [s.vehicle_id for s in got] == [1] and b.stats()["dropped"]["bad_signature"] == 0
