"""Which received states PeerVerifier lets through, and why it drops the others."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.messages import PEER_STATE_SIZE, SIGNED_PEER_STATE_SIZE, PeerState, encode_peer_state
from swarm_agent.security.keys import Roster, VehicleKey
from swarm_agent.security.peer_auth import AUTH_DROP_REASONS, PeerSigner, PeerVerifier

SWARM = "s"
KEYS = {vid: VehicleKey(vid, bytes([vid]) * 32) for vid in (1, 2, 3)}
ROSTER = Roster({vid: k.public_key for vid, k in KEYS.items()})
SIGNERS = {vid: PeerSigner(k, SWARM) for vid, k in KEYS.items()}
NOW = 1000.0


def _state(vid: int = 2, seq: int = 1, time_s: float = NOW, x: float = 0.0) -> PeerState:
    return PeerState(vid, seq, time_s, (x, 1.0), (x + 5.0, 1.0), 0.5, 20.0)


def _signed(state: PeerState, signer: PeerSigner | None = None) -> tuple[PeerState, bytes]:
    return state, (signer or SIGNERS[state.vehicle_id]).sign(encode_peer_state(state))


class Drops(dict):
    def __call__(self, reason: str) -> None:
        assert reason in AUTH_DROP_REASONS
        self[reason] = self.get(reason, 0) + 1


def _verifier(roster: Roster = ROSTER, window_s: float = 2.0, budget: int = 4, swarm: str = SWARM) -> PeerVerifier:
    return PeerVerifier(roster, swarm, window_s, budget)


def test_a_state_signed_by_its_vehicle_is_admitted():
    drops = Drops()
    state = _state()
    assert _verifier().admit([_signed(state)], NOW, drops) == [state]
    assert drops == {}


def test_the_signed_form_is_the_state_then_64_bytes():
    _, payload = _signed(_state())
    assert len(payload) == SIGNED_PEER_STATE_SIZE == PEER_STATE_SIZE + 64
    assert payload[:PEER_STATE_SIZE] == encode_peer_state(_state())


def test_a_state_signed_with_another_vehicles_key_is_dropped_as_bad_signature():
    drops = Drops()
    assert _verifier().admit([_signed(_state(vid=2), SIGNERS[3])], NOW, drops) == []
    assert drops == {"bad_signature": 1}


def test_a_forger_with_a_key_of_its_own_is_dropped_as_bad_signature():
    forger = PeerSigner(VehicleKey(2, b"\x99" * 32), SWARM)
    drops = Drops()
    assert _verifier().admit([_signed(_state(vid=2), forger)], NOW, drops) == []
    assert drops == {"bad_signature": 1}


@given(st.integers(0, SIGNED_PEER_STATE_SIZE - 1), st.integers(1, 255))
def test_any_changed_byte_of_a_signed_state_is_refused(index, flip):
    state, payload = _signed(_state())
    tampered = bytearray(payload)
    tampered[index] ^= flip
    drops = Drops()
    # the receiver decodes the 60 bytes it got; with a changed body the state no longer matches the signature
    assert _verifier().admit([(state, bytes(tampered))], NOW, drops) == []
    assert drops == {"bad_signature": 1}


def test_a_vehicle_not_in_the_roster_is_dropped_as_unknown_key():
    drops = Drops()
    stranger = PeerSigner(VehicleKey(9, b"\x09" * 32), SWARM)
    assert _verifier().admit([_signed(_state(vid=9), stranger)], NOW, drops) == []
    assert drops == {"unknown_key": 1}


def test_a_revoked_vehicle_is_dropped_as_revoked_though_its_signature_is_good():
    drops = Drops()
    roster = Roster(ROSTER.public_keys, frozenset({2}))
    assert _verifier(roster).admit([_signed(_state(vid=2))], NOW, drops) == []
    assert drops == {"revoked": 1}


def test_a_state_sent_again_is_dropped_as_replayed():
    verifier, drops = _verifier(), Drops()
    signed = _signed(_state(seq=5))
    assert verifier.admit([signed], NOW, drops) == [signed[0]]
    assert verifier.admit([signed], NOW, drops) == []
    assert verifier.admit([_signed(_state(seq=4, time_s=NOW - 0.1))], NOW, drops) == []
    assert drops == {"replayed": 2}


def test_two_copies_in_one_drain_are_admitted_once():
    drops = Drops()
    signed = _signed(_state(seq=5))
    assert _verifier().admit([signed, signed], NOW, drops) == [signed[0]]
    assert drops == {"replayed": 1}


def test_a_restarted_sender_counting_from_one_again_is_admitted_for_its_later_time():
    verifier, drops = _verifier(), Drops()
    verifier.admit([_signed(_state(seq=500, time_s=NOW))], NOW, drops)
    restarted = _state(seq=1, time_s=NOW + 1.0)
    assert verifier.admit([_signed(restarted)], NOW + 1.0, drops) == [restarted]
    assert drops == {}


def test_a_republished_state_with_the_same_time_and_a_later_seq_is_admitted():
    verifier, drops = _verifier(), Drops()
    verifier.admit([_signed(_state(seq=7))], NOW, drops)
    again = _state(seq=8)  # telemetry stale: the last known sample, repeated
    assert verifier.admit([_signed(again)], NOW + 0.1, drops) == [again]


@pytest.mark.parametrize("offset_s", [-2.5, 2.5, -1e6, 1e6])
def test_a_state_outside_the_time_window_is_dropped_as_out_of_window(offset_s):
    drops = Drops()
    assert _verifier(window_s=2.0).admit([_signed(_state(time_s=NOW + offset_s))], NOW, drops) == []
    assert drops == {"out_of_window": 1}


@pytest.mark.parametrize("offset_s", [-1.9, 0.0, 1.9])
def test_a_state_inside_the_time_window_is_admitted(offset_s):
    state = _state(time_s=NOW + offset_s)
    assert _verifier(window_s=2.0).admit([_signed(state)], NOW, Drops()) == [state]


def test_a_genuine_state_beyond_the_window_is_kept_for_the_clock_watch_the_newest_of_its_vehicle():
    verifier = _verifier(window_s=2.0)
    older, newer = _state(seq=5, time_s=NOW + 3.0), _state(seq=6, time_s=NOW + 3.1)
    verifier.admit([_signed(newer), _signed(older)], NOW, Drops())
    assert verifier.out_of_window() == [newer]
    assert verifier.out_of_window() == []  # taken


def test_a_forged_state_beyond_the_window_says_nothing_of_our_clock():
    forged = _signed(_state(vid=2, time_s=NOW + 3.0), SIGNERS[3])
    verifier = _verifier(window_s=2.0)
    verifier.admit([forged], NOW, Drops())
    assert verifier.out_of_window() == []


def test_a_recording_of_a_state_older_than_the_last_admitted_says_nothing_of_our_clock():
    verifier = _verifier(window_s=2.0)
    recorded = _state(seq=3, time_s=NOW - 10.0)
    verifier.admit([_signed(_state(seq=4))], NOW, Drops())
    verifier.admit([_signed(recorded)], NOW, Drops())
    assert verifier.out_of_window() == []


def test_without_a_time_base_of_its_own_the_receiver_skips_the_window():
    state = _state(time_s=5.0)
    assert _verifier().admit([_signed(state)], None, Drops()) == [state]


def test_a_state_of_another_swarm_does_not_verify_in_this_one():
    other = PeerSigner(KEYS[2], "other-swarm")
    drops = Drops()
    assert _verifier().admit([_signed(_state(vid=2), other)], NOW, drops) == []
    assert drops == {"bad_signature": 1}


def test_states_of_one_drain_are_delivered_oldest_first():
    states = [_state(seq=s, time_s=NOW + 0.05 * s) for s in (3, 1, 2)]
    admitted = _verifier().admit([_signed(s) for s in states], NOW, Drops())
    assert [s.seq for s in admitted] == [1, 2, 3]


class CountingVerifier(PeerVerifier):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.checks = 0

    def _verify(self, payload, key):
        self.checks += 1
        return super()._verify(payload, key)


def test_a_flood_of_forgeries_costs_at_most_the_budget_of_signature_checks_per_vehicle():
    verifier, drops = CountingVerifier(ROSTER, SWARM, 2.0, 4), Drops()
    forged = [_signed(_state(vid=2, seq=s), SIGNERS[3]) for s in range(1, 501)]
    assert verifier.admit(forged, NOW, drops) == []
    assert verifier.checks == 4
    assert drops == {"bad_signature": 4, "verify_budget": 496}


def test_over_budget_the_newest_good_state_is_taken_and_the_older_are_superseded():
    drops = Drops()
    genuine = [_signed(_state(vid=2, seq=s, time_s=NOW + 0.01 * s)) for s in range(1, 11)]
    admitted = _verifier(budget=4).admit(genuine, NOW, drops)
    assert [s.seq for s in admitted] == [10]
    assert drops == {"superseded": 9}


def test_a_flood_under_one_vehicle_leaves_the_others_admitted():
    drops = Drops()
    forged = [_signed(_state(vid=2, seq=s), SIGNERS[3]) for s in range(1, 101)]
    genuine = _state(vid=3, seq=1)
    assert _verifier().admit([*forged, _signed(genuine)], NOW, drops) == [genuine]


def test_forgeries_never_advance_the_replay_window():
    verifier, drops = _verifier(), Drops()
    verifier.admit([_signed(_state(vid=2, seq=10**9, time_s=NOW + 1.5), SIGNERS[3])], NOW, drops)
    genuine = _state(vid=2, seq=1)
    assert verifier.admit([_signed(genuine)], NOW, drops) == [genuine]
