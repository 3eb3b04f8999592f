"""The wire: the peer-state format (round trip, size, every malformed payload rejected by reason) and the swarm's Zenoh keys."""

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.messages import (
    PEER_STATE_SIZE,
    PeerState,
    PeerStateError,
    PeerStatus,
    alive_key,
    all_states_key_expr,
    all_truth_key_expr,
    area_state_key,
    decode_peer_state,
    encode_peer_state,
    state_key,
    states_key_expr,
    truth_key,
    valid_swarm_id,
    vehicle_id_of_key,
)

f32 = st.floats(-1e5, 1e5, allow_nan=False, width=32)
states = st.builds(
    PeerState,
    vehicle_id=st.integers(1, 2**32 - 1),
    seq=st.integers(0, 2**32 - 1),
    time_s=st.floats(0, 2e9, allow_nan=False),
    position_m=st.tuples(f32, f32),
    aux_position_m=st.tuples(f32, f32),
    heading_rad=st.floats(-3.0, 3.0, width=32),
    speed_m_s=st.floats(0, 100, width=32),
    status=st.sampled_from(list(PeerStatus)),
    loiter_point_m=st.tuples(f32, f32),
    ghost_radius_m=st.floats(0.5, 5000, width=32),  # 0 with the position is "none held"
)

GOOD = PeerState(3, 17, 1234.5, (10.0, -20.0), (12.0, -19.0), 0.5, 18.0)


@given(states)
def test_encoding_round_trips(state):
    assert decode_peer_state(encode_peer_state(state)) == state


def test_encoding_is_60_bytes():
    assert len(encode_peer_state(GOOD)) == PEER_STATE_SIZE == 60


def test_a_state_without_a_loiter_point_has_its_ghost_at_its_vehicle_position():
    decoded = decode_peer_state(encode_peer_state(GOOD))
    assert decoded == GOOD and decoded.loiter_point_m is None and decoded.ghost_radius_m == 0.0
    assert decoded.ghost_point_m == GOOD.position_m


def _reason(payload):
    with pytest.raises(PeerStateError) as info:
        decode_peer_state(payload)
    return info.value.reason


def _patched(offset, fmt, value):
    raw = bytearray(encode_peer_state(GOOD))
    struct.pack_into(fmt, raw, offset, value)
    return bytes(raw)


@pytest.mark.parametrize(
    "payload, reason",
    [
        (encode_peer_state(GOOD)[:-1], "size"),
        (encode_peer_state(GOOD) + b"\0", "size"),
        (b"", "size"),
        (b"XXXX" + encode_peer_state(GOOD)[4:], "magic"),
        (_patched(4, "<B", 1), "version"),
        (_patched(5, "<B", 0x80), "status"),
        (_patched(8, "<I", 0), "vehicle_id"),
        (_patched(16, "<d", float("nan")), "non_finite"),
        (_patched(24, "<f", float("inf")), "non_finite"),
        (_patched(32, "<f", 5e6), "range"),
        (_patched(44, "<f", -1.0), "range"),
        (_patched(52, "<f", float("nan")), "non_finite"),
        (_patched(48, "<f", 5e6), "range"),
        (_patched(56, "<f", -1.0), "range"),
    ],
)
def test_malformed_payload_is_rejected_by_reason(payload, reason):
    assert _reason(payload) == reason


def test_keys_of_the_swarm_key_space():
    assert state_key("s", 7) == "swarm/s/state/7"
    assert area_state_key("s", (2, -1), 7) == "swarm/s/state/2_-1/7"
    assert alive_key("s", 7) == "swarm/s/alive/7"
    assert truth_key("s", 3) == "swarm/s/truth/3"


def test_subscriptions_cover_their_keys():
    assert states_key_expr("s") == "swarm/s/state/*"
    assert states_key_expr("s", (2, -1)) == "swarm/s/state/2_-1/*"
    assert all_states_key_expr("s") == "swarm/s/state/**"
    assert all_truth_key_expr("s") == "swarm/s/truth/*"


@pytest.mark.parametrize("key, vid", [
    ("swarm/s/state/7", 7), ("swarm/s/state/2_-1/7", 7), ("swarm/s/alive/4294967295", 2**32 - 1),
    ("swarm/s/state/0", None), ("swarm/s/state/07", None), ("swarm/s/state/4294967296", None),
    ("swarm/s/state/two", None), ("swarm/s/state/", None), ("swarm/s/state/+7", None),
])
def test_vehicle_id_is_the_last_chunk_in_canonical_decimal(key, vid):
    assert vehicle_id_of_key(key) == vid


@pytest.mark.parametrize("swarm_id, ok", [
    ("paper8", True), ("a.b-c_9", True), ("", False), ("a/b", False), ("a*", False), ("a b", False),
    ("$x", False), (7, False),
])
def test_a_swarm_id_is_one_key_chunk(swarm_id, ok):
    assert valid_swarm_id(swarm_id) is ok
