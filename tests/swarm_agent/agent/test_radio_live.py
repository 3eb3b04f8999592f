"""sim_bridge.radio.LiveRadio: the simulated radio inside one agent process (peer_filter protocol).

Range on the reported (true) positions, loss by the batch radio's counter-based hash, latency and
jitter as a delay line released in arrival order; and once through a running agent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.radio import LinkModel, LiveRadio, RadioParams
from swarm_agent.messages import PeerState, Telemetry
from swarm_agent.core.neighbours import NeighbourTable

R = 1545.0  # sitl_headon.toml comm_range_m
OWN = 1


def own_at(x: float, y: float, t: float = 100.0) -> Telemetry:
    return Telemetry(t, (x, y), 0.0, 0.0, 12.0, "GUIDED", True)


def peer(seq: int, pos=(0.0, 0.0), t: float = 100.0, vid: int = 2) -> PeerState:
    return PeerState(vid, seq, t, pos, (pos[0], pos[1] + 10.0), 0.0, 12.0)


def deliver(radio: LiveRadio, table: NeighbourTable, state: PeerState, own: Telemetry, now: float) -> list:
    """What the agent does per tick: offer, release, update the table."""
    radio.offer(state, own, now)
    out = radio.release(now)
    for s in out:
        table.update(s, now)
    return out


# --- range ---------------------------------------------------------------------------------


def test_peer_beyond_range_never_reaches_the_table_and_enters_within_range():
    radio = LiveRadio(RadioParams(), OWN, R)
    table = NeighbourTable(OWN, R)
    own = own_at(0.0, 0.0)
    for seq, d in enumerate((R + 400.0, R + 50.0, R + 0.01), start=1):
        assert deliver(radio, table, peer(seq, (d, 0.0)), own, 100.0) == []
    assert table.known_ids() == [] and radio.stats()["dropped_range"] == 3
    # the next one is within R (the true distance between the two vehicles): in the table
    assert [s.seq for s in deliver(radio, table, peer(4, (0.0, R - 1.0)), own, 100.0)] == [4]
    assert table.known_ids() == [2]
    # exactly R is in range (distance <= R), as in LinkModel.in_range
    assert [s.seq for s in deliver(radio, table, peer(5, (R, 0.0)), own, 100.0)] == [5]
    # and out again: that message is lost (the table keeps what it had, a ghost later)
    assert deliver(radio, table, peer(6, (R + 1.0, 0.0)), own, 100.0) == []
    assert table.last_state(2).seq == 5
    assert radio.stats() == {"delivered": 2, "dropped_range": 4, "dropped_loss": 0, "queued": 0,
                             "dropped_no_own_position": 0, "dropped_outage": 0}


def test_explicit_radio_range_is_measured_from_our_own_position():
    radio = LiveRadio(RadioParams(range_m=500.0), OWN, R)
    own = own_at(1000.0, -200.0)
    radio.offer(peer(1, (1000.0 + 300.0, -200.0 + 400.0)), own, 100.0)  # 500 m away: in
    radio.offer(peer(2, (1000.0 + 300.0, -200.0 + 401.0)), own, 100.0)  # 500.8 m: out
    radio.offer(peer(3, (0.0, 0.0)), own, 100.0)  # 1020 m: beyond the radio, inside R: out
    assert [s.seq for s in radio.release(100.0)] == [1]
    assert radio.dropped_range == 2
    assert LinkModel(radio.link.params).in_range(np.array([500.0, 500.8]), R).tolist() == [True, False]


def test_state_arriving_before_own_position_is_not_let_through():
    """Before our first telemetry the radio cannot tell the distance: nothing gets through.

    Otherwise one early state from a peer beyond the radio's range would sit in the neighbour
    table for ever (a ghost is never dropped) although the radio never carried it.
    """
    radio = LiveRadio(RadioParams(range_m=500.0), OWN, R)
    table = NeighbourTable(OWN, R)
    assert deliver(radio, table, peer(1, (1000.0, 0.0)), None, 100.0) == []
    assert table.known_ids() == [] and radio.stats()["dropped_no_own_position"] == 1
    assert [s.seq for s in deliver(radio, table, peer(2, (100.0, 0.0)), own_at(0.0, 0.0), 100.0)] == [2]


# --- loss ----------------------------------------------------------------------------------


@pytest.mark.parametrize("loss, seed", [(0.3, 7), (0.05, 123), (0.9, 0)])
def test_loss_drops_exactly_what_the_batch_link_model_drops(loss, seed):
    params = RadioParams(loss_probability=loss, seed=seed)
    radio = LiveRadio(params, OWN, R)
    link = LinkModel(params)
    own = own_at(0.0, 0.0)
    seqs = np.arange(1, 3001)
    got = {}
    for vid in (2, 3, 17):
        for seq in seqs:
            radio.offer(peer(int(seq), (10.0, 0.0), vid=vid), own, 100.0)
        got[vid] = {s.seq for s in radio.release(100.0)}
        expected = set(seqs[link.delivered(OWN, vid, seqs)].tolist())
        assert got[vid] == expected
        assert len(expected) / len(seqs) == pytest.approx(1 - loss, abs=0.04)
    assert got[2] != got[3]  # independent per link
    # the receiver is part of the key: vehicle 5 hears another subset from the same sender
    other = LiveRadio(params, 5, R)
    for seq in seqs:
        other.offer(peer(int(seq), (10.0, 0.0)), own, 100.0)
    heard_by_5 = {s.seq for s in other.release(100.0)}
    assert heard_by_5 == set(seqs[link.delivered(5, 2, seqs)].tolist()) and heard_by_5 != got[2]


def test_loss_decision_does_not_depend_on_order_or_repetition():
    params = RadioParams(loss_probability=0.5, seed=3)
    a, b = LiveRadio(params, OWN, R), LiveRadio(params, OWN, R)
    own = own_at(0.0, 0.0)
    order = list(range(1, 401))
    for seq in order:
        a.offer(peer(seq), own, 100.0)
    for seq in reversed(order):
        b.offer(peer(seq), own, 100.0)
        b.offer(peer(seq), own, 100.0)  # the same message twice: the same fate twice
    got_a = [s.seq for s in a.release(100.0)]
    got_b = [s.seq for s in b.release(100.0)]
    assert sorted(set(got_b)) == sorted(got_a) and len(got_b) == 2 * len(got_a)


# --- latency and jitter --------------------------------------------------------------------


def test_latency_holds_each_state_until_its_time_plus_latency():
    params = RadioParams(latency_s=0.2, jitter_s=0.1, seed=11)
    link = LinkModel(params)
    own = own_at(0.0, 0.0)
    radio2 = LiveRadio(params, OWN, R)
    for seq in range(1, 51):
        t_sent = 100.0 + 0.05 * seq
        lat = float(link.latency_s(OWN, 2, seq))
        assert 0.2 <= lat < 0.3
        radio2.offer(peer(seq, t=t_sent), own, t_sent)
        before = radio2.release(t_sent + lat - 1e-6)
        assert seq not in [s.seq for s in before]
        assert radio2.stats()["queued"] >= 1
    # every state comes out exactly at its own time_s + latency, not before
    radio3 = LiveRadio(params, OWN, R)
    arrivals = {}
    for seq in range(1, 51):
        t_sent = 100.0 + 0.05 * seq
        arrivals[seq] = t_sent + float(link.latency_s(OWN, 2, seq))
        radio3.offer(peer(seq, t=t_sent), own, t_sent)
    released_at = {}
    for now in np.arange(100.0, 103.5, 0.001):
        for s in radio3.release(float(now)):
            released_at[s.seq] = float(now)
    assert set(released_at) == set(arrivals)
    for seq, t in released_at.items():
        assert arrivals[seq] <= t < arrivals[seq] + 0.0011


def test_no_delay_without_latency():
    radio = LiveRadio(RadioParams(), OWN, R)
    radio.offer(peer(1, t=100.0), own_at(0.0, 0.0), 100.0)
    assert [s.seq for s in radio.release(100.0)] == [1]


def test_out_of_order_release_is_sorted_by_arrival_and_the_table_keeps_the_newest():
    params = RadioParams(latency_s=0.05, jitter_s=0.5, seed=5)
    link = LinkModel(params)
    radio = LiveRadio(params, OWN, R)
    table = NeighbourTable(OWN, R, stale_after_s=10.0)
    own = own_at(0.0, 0.0)
    seqs = list(range(1, 21))
    sent = {seq: 100.0 + 0.02 * seq for seq in seqs}  # 20 states within 0.4 s, jitter 0.5 s
    arrival = {seq: sent[seq] + float(link.latency_s(OWN, 2, seq)) for seq in seqs}
    assert sorted(seqs, key=arrival.get) != seqs  # the jitter really reorders them
    for seq in seqs:
        radio.offer(peer(seq, t=sent[seq]), own, sent[seq])
    out = radio.release(102.0)
    assert [s.seq for s in out] == sorted(seqs, key=arrival.get)
    for s in out:
        table.update(s, 102.0)
    assert table.last_state(2).seq == 20  # the highest seq wins whatever the arrival order
    # each state arriving after a higher seq is ignored as old
    order = sorted(seqs, key=arrival.get)
    ignored = sum(seq < max(order[: k + 1]) for k, seq in enumerate(order))
    assert ignored > 0 and table.stats()["old_seq"] == ignored
    assert table.stats()["accepted"] == len(seqs) - ignored


# --- through a running agent ---------------------------------------------------------------


@pytest.mark.slow
def test_agent_with_live_radio_hears_a_peer_only_within_range(flight):
    from tests.swarm_agent.agent.test_failsafes import FakePeer

    radios = []

    def radio_for(scenario, vid):
        radios.append(LiveRadio(RadioParams(), vid, scenario.geometry.comm_range_m))
        return radios[0]

    f = flight(speedup=5.0, peer_filter_factory=radio_for)
    f.wait_phase("ENGAGED")
    truth = f.truth()
    far = FakePeer(f, position=(truth.east_m, 1700.0), aux=(truth.east_m, 2000.0))
    try:
        far.on.set()
        f.wait_agent(lambda a: radios[0].dropped_range >= 20, "the radio dropping the far peer")
        assert f.inspect(lambda a: (a.table.known_ids(), a.peers.stats()["delivered"] >= 20)) == ([], True)
        truth = f.truth()
        far.position, far.aux = (truth.east_m + 100.0, 1000.0), (truth.east_m + 100.0, 1300.0)
        f.wait_agent(lambda a: a.table.known_ids() == [2], "the peer in the table once within R")
        state = f.inspect(lambda a: a.table.last_state(2))
        assert math.dist(state.position_m, far.position) < 1e-3
        assert f.inspect(lambda a: a.phase.name) == "ENGAGED"
    finally:
        far.close()
