"""Fuzz target: a received peer state, key and payload, through ``PeerLink``'s receive checks,
unsigned and signed (the signed link's checks, then its verifier's admission).

Contract: any key and any bytes give a ``PeerState`` of the key's vehicle (not ours), or a drop
counted under exactly one reason of ``DROP_REASONS``; ``decode_peer_state`` alone gives a
``PeerState`` or a ``PeerStateError`` with such a reason; nothing else is raised.
"""

from __future__ import annotations

import math

from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.messages import (
    PeerState,
    PeerStateError,
    area_state_key,
    decode_peer_state,
    encode_peer_state,
    state_key,
    state_prefix,
    vehicle_id_of_key,
)
from swarm_agent.security.keys import Roster, VehicleKey
from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier
from swarm_agent.transport.peers import DROP_REASONS, PeerLink

INSTRUMENT = ("swarm_agent",)
SWARM = "fz"
OWN_ID = 7

NOW_S = 1.7e9
KEYS = {vid: VehicleKey(vid, bytes([vid]) * 32) for vid in (3, 12, OWN_ID)}
# never opened: their checks need no session
_LINK = PeerLink(ZenohSettings(), SWARM, OWN_ID)
ROSTER = Roster({vid: k.public_key for vid, k in KEYS.items()})


def signed_link() -> PeerLink:
    """A fresh one per input: its verifier remembers what it admitted (replays), which would
    make an input's outcome depend on the inputs before it."""
    return PeerLink(ZenohSettings(), SWARM, OWN_ID, signer=PeerSigner(KEYS[OWN_ID], SWARM),
                    verifier=PeerVerifier(ROSTER, SWARM, 2.0, 4))


def received(key: str, payload: bytes, link: PeerLink = _LINK) -> PeerState | None:
    """One received sample through the link's checks (with a verifier, its admission too), the
    contract asserted."""
    before = dict(link.stats()["dropped"])
    state = link._check(key, payload)
    if state is not None and link._verifier is not None:
        admitted = link._verifier.admit([(state, payload)], NOW_S, link._drop)
        state = admitted[0] if admitted else None
    after = link.stats()["dropped"]
    counted = {r: after[r] - before[r] for r in after if after[r] != before[r]}
    if state is None:
        [(reason, n)] = counted.items()
        assert reason in DROP_REASONS and n == 1, counted
        return None
    assert not counted, counted
    assert isinstance(state, PeerState)
    assert state.vehicle_id == vehicle_id_of_key(key) and state.vehicle_id != OWN_ID
    return state


def decoded(payload: bytes) -> PeerState | None:
    """``decode_peer_state`` alone, the contract asserted; a state re-encodes to itself."""
    try:
        state = decode_peer_state(payload)
    except PeerStateError as exc:
        assert exc.reason in DROP_REASONS, exc.reason
        return None
    values = (state.time_s, *state.position_m, *state.aux_position_m, state.heading_rad, state.speed_m_s,
              *state.ghost_point_m, state.ghost_radius_m)
    assert all(math.isfinite(v) for v in values), values
    assert decode_peer_state(encode_peer_state(state)) == state
    return state


def split(data: bytes) -> tuple[str, bytes]:
    """Input layout: one byte of flags and key length, the key's tail, the payload.

    Flag 0x80 puts our swarm's state prefix before the tail (where the decoder is reached)."""
    if not data:
        return "", b""
    head, rest = data[0], data[1:]
    n = head & 0x3F
    tail = rest[:n].decode("utf-8", "replace")
    key = state_prefix(SWARM) + tail if head & 0x80 else tail
    return key, rest[n:]


def check(data: bytes) -> None:
    key, payload = split(data)
    decoded(payload)
    received(key, payload)
    received(key, payload, signed_link())


def _input(key_tail: str, payload: bytes, prefixed: bool = True) -> bytes:
    tail = key_tail.encode()
    return bytes([(0x80 if prefixed else 0) | len(tail)]) + tail + payload


def seeds() -> list[bytes]:
    """Valid states under their own keys (with and without area cells), and near misses."""
    prefix = state_prefix(SWARM)
    a = PeerState(3, 41, 1.7e9, (120.5, -80.25), (130.0, -75.0), 0.5, 21.0)
    b = PeerState(12, 7, 1.7e9 + 0.05, (-900.0, 400.0), (-890.0, 410.0), -3.0, 18.5, 12, (-850.0, 450.0), 180.0)
    out = []
    for s in (a, b):
        payload = encode_peer_state(s)
        for key in (state_key(SWARM, s.vehicle_id), area_state_key(SWARM, (1, -2), s.vehicle_id)):
            out.append(_input(key.removeprefix(prefix), payload))
        out.append(_input(str(OWN_ID), payload))  # id mismatch
        out.append(_input(f"{s.vehicle_id}", payload[:-1]))  # short
        out.append(_input(state_key("other", s.vehicle_id), payload, prefixed=False))
        signed = PeerSigner(KEYS[s.vehicle_id], SWARM).sign(payload)
        out.append(_input(state_key(SWARM, s.vehicle_id).removeprefix(prefix), signed))
        out.append(_input(state_key(SWARM, s.vehicle_id).removeprefix(prefix), signed[:-1] + b"\0"))  # forged
    return out
