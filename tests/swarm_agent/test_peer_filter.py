"""What stands between the peer subscription and the neighbour table: in flight, nothing."""

from swarm_agent.messages import PeerState
from swarm_agent.peer_filter import DirectDelivery


def _state(vid: int, seq: int) -> PeerState:
    return PeerState(vid, seq, float(seq), (0.0, 0.0), (1.0, 1.0), 0.0, 12.0)


def test_direct_delivery_releases_every_offered_state_in_arrival_order():
    f = DirectDelivery()
    offered = [_state(2, 1), _state(3, 1), _state(2, 2)]
    for s in offered:
        f.offer(s, None, 10.0)
    assert f.release(10.0) == offered


def test_direct_delivery_releases_a_state_once():
    f = DirectDelivery()
    f.offer(_state(2, 1), None, 10.0)
    f.release(10.0)
    assert f.release(11.0) == []


def test_direct_delivery_counts_what_it_delivered():
    f = DirectDelivery()
    for seq in (1, 2):
        f.offer(_state(2, seq), None, 10.0)
    f.release(10.0)
    assert f.stats() == {"delivered": 2}
