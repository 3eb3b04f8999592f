"""Simulated radio: seeded loss and jitter, the same fate for a message however it is asked."""

import argparse

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.radio import (DelayedNeighbourView, LinkModel, RadioParams, add_radio_overrides, link_key, link_uniform,
                              radio_with_overrides)
from swarm_agent.core.neighbours import NeighbourTable
from swarm_agent.messages import PeerState
from swarm_agent.config.errors import ConfigError


def test_loss_rate_matches_the_probability():
    link = LinkModel(RadioParams(loss_probability=0.3, seed=4))
    seq = np.arange(200_000)
    delivered = link.delivered(1, 2, seq)
    assert delivered.mean() == pytest.approx(0.7, abs=0.01)


def test_a_message_fate_does_not_depend_on_how_it_is_queried():
    link = LinkModel(RadioParams(loss_probability=0.5, jitter_s=0.02, seed=9))
    receivers, senders, seq = np.array([1, 2, 3, 1]), np.array([2, 1, 1, 3]), np.array([10, 10, 11, 12])
    together = link.delivered(receivers, senders, seq)
    alone = [bool(link.delivered(r, s, q)) for r, s, q in zip(receivers, senders, seq)]
    assert together.tolist() == alone
    assert link.latency_s(receivers, senders, seq) == pytest.approx(
        [float(link.latency_s(r, s, q)) for r, s, q in zip(receivers, senders, seq)]
    )


def test_different_seeds_lose_different_messages():
    seq = np.arange(1000)
    a = LinkModel(RadioParams(loss_probability=0.5, seed=1)).delivered(1, 2, seq)
    b = LinkModel(RadioParams(loss_probability=0.5, seed=2)).delivered(1, 2, seq)
    assert (a != b).mean() > 0.3


def test_the_two_directions_of_a_link_fail_independently():
    link = LinkModel(RadioParams(loss_probability=0.5, seed=3))
    seq = np.arange(1000)
    assert (link.delivered(1, 2, seq) != link.delivered(2, 1, seq)).mean() > 0.3


def test_latency_lies_within_latency_plus_jitter():
    link = LinkModel(RadioParams(latency_s=0.05, jitter_s=0.02, seed=1))
    lat = link.latency_s(1, 2, np.arange(10_000))
    assert lat.min() >= 0.05 and lat.max() < 0.07
    assert lat.std() > 0.004


def test_range_limit_applies_to_true_distance():
    link = LinkModel(RadioParams(range_m=100.0))
    assert link.in_range(np.array([99.9, 100.0, 100.1]), default_range_m=40.0).tolist() == [True, True, False]


def test_delayed_view_holds_the_newest_message_that_has_arrived():
    dt = 0.01
    link = LinkModel(RadioParams(latency_s=0.03))
    view = DelayedNeighbourView(link, n=2, dt_s=dt, ids=np.array([1, 2]))
    for step in range(10):
        view.publish(step, np.array([[step, 0.0], [step, 1.0]], dtype=float))
    mask, aux, ages, _ = view.heard(9, np.array([0]), np.array([1]))
    assert mask.tolist() == [True]
    assert aux[0].tolist() == [6.0, 1.0]  # sent at step 6, arrived at step 9
    assert ages.tolist() == [3]


def test_delayed_view_skips_lost_messages_to_the_last_delivered():
    link = LinkModel(RadioParams(loss_probability=0.6, seed=5))
    view = DelayedNeighbourView(link, n=2, dt_s=0.01, ids=np.array([1, 2]))
    for step in range(50):
        view.publish(step, np.full((2, 2), float(step)))
    mask, aux, ages, _ = view.heard(49, np.array([0]), np.array([1]))
    expected_age = next(a for a in range(50) if link.delivered(1, 2, 49 - a))
    assert ages.tolist() == [expected_age] and aux[0, 0] == 49 - expected_age


@given(st.sampled_from([0.0, 0.3, 0.8]), st.sampled_from([0.0, 0.03, 0.05]), st.sampled_from([0.0, 0.05]),
       st.integers(1, 3), st.integers(0, 2**32 - 1))
def test_each_link_hears_the_newest_state_delivered_and_arrived_as_one_message_at_a_time_finds(
        loss, latency_s, jitter_s, publish_every, seed):
    dt, ids = 0.05, np.array([3, 7, 11])
    link = LinkModel(RadioParams(loss_probability=loss, latency_s=latency_s, jitter_s=jitter_s, seed=seed))
    view = DelayedNeighbourView(link, n=3, dt_s=dt, ids=ids, publish_every=publish_every)
    receiver, sender = np.array([0, 0, 1, 1, 2, 2]), np.array([1, 2, 0, 2, 0, 1])
    for step in range(60):
        view.publish(step, np.full((3, 2), float(step)))
        mask, _, ages, _ = view.heard(step, receiver, sender)
        expected = []
        for r, s in zip(ids[receiver].tolist(), ids[sender].tolist()):  # the live radio's per-message fate
            expected.append(next((age for age in range(min(view.depth, step + 1)) if (step - age) % publish_every == 0
                                  and link.delivered_one(r, s, step - age)
                                  and (step - age) * dt + link.latency_one_s(r, s, step - age) <= step * dt + 1e-12),
                                 None))
        assert mask.tolist() == [age is not None for age in expected]
        assert ages.tolist() == [age for age in expected if age is not None]


def _ghost_view(dt=0.05, ghost_after_s=0.5, max_age_s=1.0):
    return DelayedNeighbourView(LinkModel(RadioParams(max_age_s=max_age_s)), n=2, dt_s=dt, ids=np.array([1, 2]),
                                ghost_after_s=ghost_after_s)


def _publish(view, step):
    view.publish(step, np.array([[step, 0.0], [step, 1.0]], dtype=float),
                 np.array([[-step, 0.0], [-step, 1.0]], dtype=float))


def test_a_silenced_sender_is_a_ghost_at_its_last_loiter_point_once_its_state_is_stale():
    view = _ghost_view()
    for step in range(20):
        _publish(view, step)
    view.silence(np.array([1]), 19)
    seen = []
    for step in range(20, 80):
        _publish(view, step)
        mask, aux, ages, ghost = view.heard(step, np.array([0]), np.array([1]))
        seen.append((mask[0], ghost[0], aux[0].tolist()))
    assert all(heard for heard, _, _ in seen)  # never dropped by age
    assert [g for _, g, _ in seen] == [False] * 10 + [True] * 50  # 0.5 s after its last state at step 19
    assert seen[5][2] == [19.0, 1.0]  # its last auxiliary while fresh
    assert all(point == [-19.0, 1.0] for _, g, point in seen if g)  # then the loiter point it last sent


def test_a_live_sender_is_never_a_ghost_on_an_ideal_link():
    view = _ghost_view()
    for step in range(40):
        _publish(view, step)
        _, _, _, ghost = view.heard(step, np.array([0]), np.array([1]))
        assert not ghost.any()


@pytest.mark.parametrize(
    "raw, field",
    [
        ({"loss_probability": 1.0}, "loss_probability"),
        ({"latency_s": -0.1}, "latency_s"),
        ({"range_m": 0}, "range_m"),
        ({"latency_s": 2.0}, "max_age_s"),
        ({"latency_s": "slow", "jitter_s": "ish"}, "latency_s"),
        ({"latency_s": [0.1]}, "latency_s"),
        ({"los": 0.1}, "los"),
    ],
)
def test_bad_radio_settings_are_refused_by_field(raw, field):
    with pytest.raises(ConfigError, match=f"radio.{field}"):
        RadioParams.from_dict(raw)


@given(st.integers(1, 65535), st.integers(1, 65535), st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
def test_one_message_fate_equals_the_vectorised_fate_bit_for_bit(receiver, sender, seq, seed):
    link = LinkModel(RadioParams(loss_probability=0.4, latency_s=0.02, jitter_s=0.03, seed=seed))
    assert link.uniform_one(receiver, sender, seq, 1) == float(link._uniform(receiver, sender, seq, 1))
    assert link.delivered_one(receiver, sender, seq) == bool(link.delivered(receiver, sender, seq))
    assert link.latency_one_s(receiver, sender, seq) == float(link.latency_s(receiver, sender, seq))


@given(st.integers(1, 65535), st.integers(1, 65535), st.lists(st.integers(0, 2**63), min_size=1, max_size=5),
       st.integers(0, 2**32 - 1), st.sampled_from([1, 2]))
def test_a_links_key_kept_for_every_seq_draws_each_message_as_the_live_radio_does(receiver, sender, seqs, seed,
                                                                                     stream):
    link = LinkModel(RadioParams(loss_probability=0.4, latency_s=0.02, jitter_s=0.03, seed=seed))
    with np.errstate(over="ignore"):
        key = link_key(np.uint64(seed), np.uint64(receiver), np.uint64(sender), np.uint64(stream))
        draws = [float(link_uniform(key, np.uint64(seq))) for seq in seqs]
    assert draws == [link.uniform_one(receiver, sender, seq, stream) for seq in seqs]


def test_command_line_overrides_replace_the_radio_table_in_its_units():
    parser = argparse.ArgumentParser()
    add_radio_overrides(parser)
    table = {"loss_probability": 0.5, "latency_s": 0.2, "range_m": 800.0}
    radio = radio_with_overrides(table, parser.parse_args(["--loss", "0.1", "--latency", "50", "--jitter", "20"]))
    assert (radio.loss_probability, radio.latency_s, radio.jitter_s, radio.range_m) == (0.1, 0.05, 0.02, 800.0)
    assert radio_with_overrides(table, parser.parse_args([])) == RadioParams(range_m=800.0, loss_probability=0.5,
                                                                             latency_s=0.2)


def test_the_views_ghosts_are_the_agents_neighbour_table_ones_on_a_lossy_link():
    # the same states, lost on the same draws, fed to the agent's NeighbourTable: every step the
    # view and the table agree on whether the sender is a ghost and where its auxiliary is
    dt, silent_after, stale_after = 0.05, 60, 0.5
    link = LinkModel(RadioParams(loss_probability=0.5, seed=9))
    view = DelayedNeighbourView(link, n=2, dt_s=dt, ids=np.array([1, 2]), ghost_after_s=stale_after)
    table = NeighbourTable(own_id=1, comm_range_m=1e9, stale_after_s=stale_after)
    for step in range(140):
        aux = np.array([[0.0, 0.0], [step, 1.0]])
        loiter = np.array([[0.0, 0.0], [-(step // 20), 1.0]])  # moved once per reposition period
        if step == silent_after:
            view.silence(np.array([1]), step - 1)
        view.publish(step, aux, loiter)
        if step < silent_after and link.delivered(1, 2, step):
            table.update(PeerState(2, step, step * dt, (step, 0.0), tuple(aux[1]), 0.0, 1.0,
                                   loiter_point_m=tuple(loiter[1])), step * dt)
        mask, heard, _, ghost = view.heard(step, np.array([0]), np.array([1]))
        known = table.neighbours(step * dt, (0.0, 0.0))
        assert mask.tolist() == [len(known) == 1]
        if len(known):
            assert ghost.tolist() == known.ghost.tolist()
            assert heard.tolist() == known.aux_position_m.tolist()
