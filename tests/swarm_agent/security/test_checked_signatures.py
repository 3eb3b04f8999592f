"""Signature checks shared by the verifiers of the agents of one process."""

from __future__ import annotations

import pytest

from swarm_agent.messages import encode_peer_state
from swarm_agent.security.keys import Roster
from swarm_agent.security.peer_auth import CheckedSignatures, PeerSigner, PeerVerifier
from tests.swarm_agent.security.test_peer_auth import KEYS, NOW, ROSTER, SIGNERS, SWARM, Drops, _signed, _state


def _pair(checked: CheckedSignatures, roster: Roster = ROSTER) -> tuple[PeerVerifier, PeerVerifier]:
    return PeerVerifier(roster, SWARM, 2.0, 4, checked), PeerVerifier(ROSTER, SWARM, 2.0, 4, checked)


def test_a_state_checked_by_one_agent_is_admitted_by_another_without_a_second_check():
    first, second = _pair(CheckedSignatures())
    signed = _signed(_state())
    assert first.admit([signed], NOW, Drops()) == second.admit([signed], NOW, Drops()) == [signed[0]]
    assert first.stats()["signature_checks"] == 1 and second.stats()["signature_checks"] == 0
    assert second.stats()["signature_checks_shared"] == 1


def test_a_tampered_copy_of_a_checked_state_is_still_refused():
    first, second = _pair(CheckedSignatures())
    state, payload = _signed(_state())
    first.admit([(state, payload)], NOW, Drops())
    tampered = bytearray(payload)
    tampered[20] ^= 1
    drops = Drops()
    assert second.admit([(state, bytes(tampered))], NOW, drops) == [] and drops == {"bad_signature": 1}


def test_a_forgery_found_by_one_agent_is_refused_by_the_others_too():
    first, second = _pair(CheckedSignatures())
    forged = _signed(_state(vid=2), SIGNERS[3])
    for verifier in (first, second):
        drops = Drops()
        assert verifier.admit([forged], NOW, drops) == [] and drops == {"bad_signature": 1}
    assert second.stats()["signature_checks_shared"] == 1


def test_each_agent_still_applies_its_own_roster():
    revoked = Roster(ROSTER.public_keys, frozenset({2}))
    checked = CheckedSignatures()
    PeerVerifier(ROSTER, SWARM, 2.0, 4, checked).admit([_signed(_state())], NOW, Drops())
    drops = Drops()
    assert PeerVerifier(revoked, SWARM, 2.0, 4, checked).admit([_signed(_state())], NOW, drops) == []
    assert drops == {"revoked": 1}


def test_each_agent_still_refuses_a_replay_it_has_seen():
    first, second = _pair(CheckedSignatures())
    signed = _signed(_state())
    second.admit([signed], NOW, Drops())
    drops = Drops()
    assert second.admit([signed], NOW, drops) == [] and drops == {"replayed": 1}


def test_the_oldest_outcomes_go_first_beyond_the_capacity():
    checked = CheckedSignatures(capacity=2)
    key = ROSTER.public_keys[2]
    payloads = [encode_peer_state(_state(seq=k)) for k in range(3)]
    for p in payloads:
        checked.remember(key, p, True)
    assert checked.outcome(key, payloads[0]) is None and checked.outcome(key, payloads[2]) is True


def test_a_capacity_below_one_is_refused():
    with pytest.raises(ValueError, match="capacity"):
        CheckedSignatures(capacity=0)


def test_a_state_checked_in_one_swarm_is_checked_again_in_another():
    checked = CheckedSignatures()
    signed = _signed(_state())
    PeerVerifier(ROSTER, SWARM, 2.0, 4, checked).admit([signed], NOW, Drops())
    other = PeerVerifier(ROSTER, "other", 2.0, 4, checked)
    drops = Drops()
    assert other.admit([signed], NOW, drops) == [] and drops == {"bad_signature": 1}
    assert other.stats()["signature_checks"] == 1


def test_a_state_signed_in_the_process_is_admitted_by_its_other_agents_without_a_check():
    checked = CheckedSignatures()
    signed = _signed(_state(), PeerSigner(KEYS[2], SWARM, checked))
    verifier = PeerVerifier(ROSTER, SWARM, 2.0, 4, checked)
    assert verifier.admit([signed], NOW, Drops()) == [signed[0]]
    assert verifier.stats()["signature_checks"] == 0 and verifier.stats()["signature_checks_shared"] == 1


def test_a_tampered_copy_of_a_state_signed_in_the_process_is_checked_and_refused():
    checked = CheckedSignatures()
    state, payload = _signed(_state(), PeerSigner(KEYS[2], SWARM, checked))
    tampered = bytearray(payload)
    tampered[20] ^= 1
    verifier, drops = PeerVerifier(ROSTER, SWARM, 2.0, 4, checked), Drops()
    assert verifier.admit([(state, bytes(tampered))], NOW, drops) == [] and drops == {"bad_signature": 1}
    assert verifier.stats()["signature_checks"] == 1


def test_a_state_signed_in_the_process_under_a_key_the_roster_does_not_list_is_refused():
    checked = CheckedSignatures()
    rotated = Roster({**ROSTER.public_keys, 2: KEYS[3].public_key})  # vehicle 2's key replaced
    signed = _signed(_state(), PeerSigner(KEYS[2], SWARM, checked))
    verifier, drops = PeerVerifier(rotated, SWARM, 2.0, 4, checked), Drops()
    assert verifier.admit([signed], NOW, drops) == [] and drops == {"bad_signature": 1}
