"""The peer states of one process's links received once (``SharedIntake``, swarm-sim run
--agents-per-process K): each link hears through it what its own subscriptions would bring, and
judges it by its own rules."""

from __future__ import annotations

import pytest

from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.messages import PeerState, area_state_key, encode_peer_state, state_key
from swarm_agent.security.keys import generate_keys, load_vehicle_key
from swarm_agent.security.peer_auth import CheckedSignatures, PeerSigner, PeerVerifier
from swarm_agent.transport.peers import PeerLink, SharedIntake, open_session
from tests.swarm_agent.transport.test_peers import _free_port, _wait

SWARM = "t"
CELL_M = 1000.0


def _state(vid: int, seq: int, east: float = 0.0, north: float = 0.0) -> PeerState:
    return PeerState(vid, seq, 100.0 + seq, (east, north), (east + 5.0, north), 0.5, 20.0)


@pytest.fixture
def process():
    """A session as an agent process opens it, and a factory of links on it: through the
    intake (``fed=True``) or on subscriptions of their own."""
    session = open_session(ZenohSettings(listen=[f"tcp/127.0.0.1:{_free_port()}"]))
    intakes: dict[bool, SharedIntake] = {}
    links: list[PeerLink] = []

    def link(vehicle_id: int, fed: bool = True, area_cell_m: float = 0.0, **kwargs) -> PeerLink:
        intake = None
        if fed:
            cells = bool(area_cell_m)
            intake = intakes.get(cells) or intakes.setdefault(cells, SharedIntake(session, SWARM, cells).open())
        made = PeerLink(None, SWARM, vehicle_id, session=session, intake=intake, area_cell_m=area_cell_m,
                        **kwargs).open()
        links.append(made)
        return made

    def drain_until(link: PeerLink, predicate, now_s: float | None = None) -> list[PeerState]:
        got: list[PeerState] = []

        def step():
            for intake in intakes.values():
                intake.drain()
            got.extend(s for s, _ in link.poll(now_s))
            return predicate(got)

        assert _wait(step), got
        return got

    link.session, link.intakes, link.drain_until = session, intakes, drain_until
    yield link
    for made in links:
        made.close()
    for intake in intakes.values():
        intake.close()
    session.close()


def test_every_link_of_the_process_hears_a_state_the_intake_received_once(process):
    a, b, c = process(1), process(2), process(3)
    c.publish(_state(3, 1))
    for link in (a, b):
        assert [s.vehicle_id for s in process.drain_until(link, lambda got: got)] == [3]
    assert process.intakes[False].drained == 1


def test_a_link_fed_by_the_intake_delivers_and_drops_what_its_own_subscriptions_would(process):
    fed, own = process(1), process(2, fed=False)
    puts = [(state_key(SWARM, 3), encode_peer_state(_state(3, 1))),
            (state_key(SWARM, 3), b"SWPS" + bytes(56)),  # a bad version
            (state_key(SWARM, 3), bytes(10)),  # too short
            (state_key(SWARM, 4), encode_peer_state(_state(3, 2))),  # another vehicle's key
            (state_key(SWARM, 1), encode_peer_state(_state(1, 9))),  # the fed link's own id
            (state_key(SWARM, 2), encode_peer_state(_state(2, 9))),  # the other's
            (f"swarm/{SWARM}/state/x", encode_peer_state(_state(3, 3))),  # not a vehicle id
            (state_key(SWARM, 3), bytes(5000))]  # too large to copy
    for key, payload in puts:
        process.session.put(key, payload)
    total = len(puts)
    process.drain_until(fed, lambda _: fed.stats()["received"] == total)
    _wait(lambda: own.poll() is not None and own.stats()["received"] == total)

    def judged(link: PeerLink, own_id: int) -> dict:
        s = link.stats()
        dropped = {reason: n for reason, n in s["dropped"].items() if n}
        return {"delivered": s["delivered"], **dropped}

    mine, theirs = judged(fed, 1), judged(own, 2)
    assert mine == theirs == {"delivered": 2, "version": 1, "size": 2, "id_mismatch": 1, "own_id": 1, "key": 1}


def test_a_link_sets_its_own_echo_from_the_intake_aside(process):
    a, b = process(1), process(2)
    for seq in range(1, 4):
        a.publish(_state(1, seq))
    process.drain_until(b, lambda got: len(got) == 3)
    process.drain_until(a, lambda _: a.stats()["echoed"] == 3)
    assert sum(a.stats()["dropped"].values()) == 0


def test_with_area_cells_a_fed_link_hears_only_its_nine_cells_and_follows_itself(process):
    a = process(1, area_cell_m=CELL_M)
    a.publish(_state(1, 1, 100.0, 100.0))  # cell (0, 0): a listens to (-1..1, -1..1)
    near = encode_peer_state(_state(2, 1, -900.0, 1900.0))
    far = encode_peer_state(_state(3, 1, 2500.0, 100.0))
    process.session.put(area_state_key(SWARM, (2, 0), 3), far)
    process.session.put(area_state_key(SWARM, (-1, 1), 2), near)
    assert [s.vehicle_id for s in process.drain_until(a, lambda got: got)] == [2]
    stats = a.stats()
    assert stats["received"] - stats["echoed"] == 1  # the state two cells away was never put in its inbox
    a.publish(_state(1, 2, 1500.0, 100.0))  # now cell (1, 0): (2, 0) is next to it
    process.session.put(area_state_key(SWARM, (2, 0), 3), encode_peer_state(_state(3, 2, 2500.0, 100.0)))
    assert [s.vehicle_id for s in process.drain_until(a, lambda got: got)] == [3]


def test_a_closed_link_is_fed_no_more_and_the_others_still_are(process):
    a, b, c = process(1), process(2), process(3)
    a.close()
    c.publish(_state(3, 1))
    assert [s.vehicle_id for s in process.drain_until(b, lambda got: got)] == [3]
    assert a.stats()["received"] == 0


def test_signed_states_through_the_intake_are_checked_once_for_the_process(process, tmp_path):
    roster = generate_keys([1, 2, 3], tmp_path)
    checked = CheckedSignatures()
    signer = PeerSigner(load_vehicle_key(tmp_path / "vehicle-1.key", 1), SWARM)
    a = process(1, signer=signer)
    b = process(2, verifier=PeerVerifier(roster, SWARM, 2.0, 4, checked))
    c = process(3, verifier=PeerVerifier(roster, SWARM, 2.0, 4, checked))
    a.publish(_state(1, 1))
    for link in (b, c):
        assert [s.vehicle_id for s in process.drain_until(link, lambda got: got, now_s=101.0)] == [1]
    checks = [link.stats()["signature_checks"] for link in (b, c)]
    shared = [link.stats()["signature_checks_shared"] for link in (b, c)]
    assert sorted(checks) == [0, 1] and sorted(shared) == [0, 1]


def test_an_intake_on_another_session_or_swarm_is_refused(process):
    other = SharedIntake(process.session, "another", False)
    with pytest.raises(ValueError, match="intake"):
        PeerLink(None, SWARM, 1, session=process.session, intake=other)
    with pytest.raises(ValueError, match="intake"):
        PeerLink(None, SWARM, 1, session=process.session, intake=SharedIntake(process.session, SWARM, True))
