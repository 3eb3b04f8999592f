"""Independent swarms flown side by side in one set of arrays (``sim_bridge/batch/engine.py``)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.batch.engine import BatchModel, NeighbourSearch, Swarms, SwarmTally, neighbour_links
from sim_bridge.batch.motion import advance_unicycle
from sim_bridge.output.metrics import conflict_intervals
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG


def test_neighbour_links_honour_the_range_both_ways():
    pos = np.array([[0.0, 0.0], [39.9, 0.0], [79.8, 0.0], [0.0, 40.1]])
    receiver, sender = neighbour_links(pos, 40.0)
    assert sorted(zip(receiver.tolist(), sender.tolist())) == [(0, 1), (1, 0), (1, 2), (2, 1)]


def test_neighbour_links_match_all_pairs_on_a_random_swarm():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 500, (400, 2))
    receiver, sender = neighbour_links(pos, 40.0)
    d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
    expected = set(zip(*np.nonzero((d <= 40.0) & ~np.eye(400, dtype=bool))))
    assert set(zip(receiver.tolist(), sender.tolist())) == expected


def test_verlet_neighbour_list_stays_exact_while_vehicles_move():
    rng = np.random.default_rng(1)
    n, v, dt = 300, 2.0, 0.05
    pos = rng.uniform(0, 300, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    search = NeighbourSearch(40.0, v, dt)
    for _ in range(200):  # several list rebuilds
        a, b, d2 = search.pairs(pos)
        d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
        expected = set(zip(*np.nonzero(np.triu(d <= 40.0, k=1))))
        assert set(zip(a.tolist(), b.tolist())) == expected
        assert np.allclose(np.sqrt(d2), d[a, b])
        pos, heading = advance_unicycle(pos, heading, np.full(n, v), rng.uniform(-1, 1, n), dt)
    assert search.builds >= 2


def test_unicycle_step_is_exact_on_a_circle():
    # omega = v / rho flies a circle of radius rho: many small steps land back on it exactly.
    pos, phi = np.array([[10.0, 0.0]]), np.array([math.pi / 2])
    v, w = np.array([2.0]), np.array([0.2])
    for _ in range(1000):
        pos, phi = advance_unicycle(pos, phi, v, w, 0.05)
    assert np.hypot(*pos[0]) == pytest.approx(10.0, abs=1e-9)


def test_unicycle_counter_clockwise_turn_goes_left():
    pos, _ = advance_unicycle(np.zeros((1, 2)), np.array([0.0]), np.array([1.0]), np.array([0.5]), 1.0)
    assert pos[0, 1] > 0



def _fly(swarm: Swarms, steps: int) -> Swarms:
    for _ in range(steps):
        _, out = swarm.control()
        swarm.advance(out)
    return swarm


def test_rows_of_different_groups_are_never_paired_however_close():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [2.0, 0.0]])
    a, b, _ = NeighbourSearch(40.0, 1.0, 0.05, group=np.array([0, 0, 1, 1])).pairs(pos)
    assert sorted(zip(a.tolist(), b.tolist())) == [(0, 1), (2, 3)]


def test_a_swarm_flies_beside_others_exactly_as_it_flies_alone():
    headon = load_scenario(CONFIG / "headon2.toml")
    radio = RadioParams(loss_probability=0.2, latency_s=0.1, jitter_s=0.05, seed=7)
    alone = _fly(Swarms([headon], [radio], 0.05), 1500)
    together = _fly(Swarms([headon, headon, headon], [replace(radio, seed=s) for s in (3, 7, 11)], 0.05), 1500)
    assert np.array_equal(together.position[2:4], alone.position)
    assert np.array_equal(together.aux[2:4], alone.aux)
    assert together.tally.min_vehicle_m[1] == alone.tally.min_vehicle_m[0]


def test_each_swarm_draws_its_own_radio_from_its_seed():
    headon = load_scenario(CONFIG / "headon2.toml")
    radios = [RadioParams(loss_probability=0.5, seed=s) for s in (1, 2)]
    swarm = _fly(Swarms([headon, headon], radios, 0.05), 3000)
    assert not np.array_equal(swarm.position[0:2], swarm.position[2:4])


def test_swarms_flown_together_must_share_the_radio_but_for_its_seed():
    headon = load_scenario(CONFIG / "headon2.toml")
    with pytest.raises(ValueError, match="same radio"):
        Swarms([headon, headon], [RadioParams(), RadioParams(latency_s=0.1)], 0.05)


def test_a_lagging_turn_reaches_its_command_at_the_lag_time_constant():
    headon = load_scenario(CONFIG / "headon2.toml")
    swarm = Swarms([headon], [RadioParams()], 0.05, BatchModel(turn_lag_s=0.5))
    _, out = swarm.control()
    command = out.turn_rate_rad_s.copy()
    out = out._replace(turn_rate_rad_s=command)
    for _ in range(10):  # 0.5 s: one time constant
        swarm.advance(out)
    assert swarm.turn_rate == pytest.approx(command * (1 - math.exp(-1.0)))


def test_a_delayed_turn_flies_straight_for_the_dead_time():
    headon = load_scenario(CONFIG / "headon2.toml")
    swarm = Swarms([headon], [RadioParams()], 0.05, BatchModel(turn_delay_s=0.3))
    heading = swarm.heading.copy()
    _, out = swarm.control()
    out = out._replace(turn_rate_rad_s=np.full(2, 0.5))
    for _ in range(6):
        swarm.advance(out)
    assert np.array_equal(swarm.heading, heading)
    swarm.advance(out)
    assert not np.array_equal(swarm.heading, heading)


def test_with_a_publication_period_peers_hear_only_the_states_published():
    model = BatchModel(publish_rate_hz=5.0)
    assert model.publish_every(0.05) == 4 and BatchModel().publish_every(0.05) == 1
    swarm = Swarms([load_scenario(CONFIG / "headon2.toml")], [RadioParams()], 0.05, model)
    assert swarm.view is not None and swarm.view.publish_every == 4


@pytest.mark.parametrize("field, value", [("turn_lag_s", -1.0), ("publish_rate_hz", float("nan")), ("substeps", 0)])
def test_a_bad_batch_table_names_the_field(field, value):
    problems = replace(BatchModel(), **{field: value}).check()
    assert len(problems) == 1 and f"batch.{field}" in problems[0].message


def test_with_margins_applied_the_controller_flies_the_inflated_radii_and_is_judged_by_them():
    from swarm_agent.core.margins import Conditions, MarginSettings, margins
    # Table I's slow type with an auxiliary slower than its aircraft and a heading gain the lag
    # allows (docs/controller.md section 10), in a range that leaves the margins a band
    headon = load_scenario(CONFIG / "headon2.toml", [
        "swarm.comm_range_m=150.0", "swarm.R_alpha_m=120.0", "swarm.h_alpha_m=90.0",
        "vehicle_types.slow.kappa_alpha_m_s=0.05", "vehicle_types.slow.k_heading_rad_s=0.9"])
    radio = RadioParams(latency_s=0.1, loss_probability=0.2)
    swarm = Swarms([headon], [radio], 0.05, BatchModel(turn_lag_s=0.3), MarginSettings(apply=True, lost_states=2))
    expected = margins(headon.geometry, headon.gains(), Conditions(0.05, 0.3, 0.0, 0.1 + 3 * 0.05))
    assert swarm.geometry == expected.geometry
    assert swarm.r_b_bound_m.tolist() == list(expected.r_b_m)
    assert swarm.tally.r_alpha_m == pytest.approx(headon.geometry.safe_distance_m + 2 * max(expected.r_b_m))
    plain = Swarms([headon], [radio], 0.05)
    assert plain.geometry == headon.geometry and plain.tally.r_alpha_m == headon.geometry.r_alpha_m


def test_swarms_flown_together_must_share_their_heading_law():
    paper8 = load_scenario(CONFIG / "paper8.toml")
    with pytest.raises(ValueError, match="same geometry and laws"):
        Swarms([paper8, replace(paper8, heading_law="standoff")], [RadioParams()] * 2, 0.01)


def _tally_one_swarm(avoiding_steps, dt_s):
    tally = SwarmTally(np.zeros(2, dtype=np.int64), 1, 1.0, 2.0, np.ones(2), dt_s)
    for k, avoiding in enumerate(avoiding_steps):
        tally.avoided(k * dt_s, np.array([avoiding, False]))
    return tally


def test_a_swarm_avoiding_in_and_out_within_the_clear_time_has_one_conflict():
    steps = [True] * 8 + [False] * 7 + [True] * 4 + [False] * 7 + [True] * 2  # 0.25 s steps: clear twice for 1.75 s
    tally = _tally_one_swarm(steps, 0.25)
    assert tally.conflicts[0] == 1
    assert tally.conflict_since_s[0] == 0.0


def test_a_conflict_closes_once_the_swarm_stayed_clear_for_the_clear_time():
    tally = _tally_one_swarm([True] * 4 + [False] * 8 + [True], 0.25)  # clear for 8 steps of 0.25 s
    assert tally.conflicts[0] == 2
    assert tally.conflict_since_s[0] == 12 * 0.25


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=80))
def test_the_tallys_conflicts_are_the_intervals_a_swarm_runs_metrics_finds(avoiding_steps):
    dt_s = 0.125  # exact in binary: both rules meet their edges on the same steps
    tally = _tally_one_swarm(avoiding_steps, dt_s)
    t = np.arange(len(avoiding_steps)) * dt_s
    intervals = conflict_intervals(t, np.where(avoiding_steps, 0.0, 1.0), 0.5)
    assert tally.conflicts[0] == len(intervals)
    opened = tally.open_conflict_s(float(t[-1]))[0]
    open_at_end = bool(intervals) and intervals[-1]["end_s"] == t[-1]
    assert np.isfinite(opened) == open_at_end
    if open_at_end:
        assert opened == t[-1] - intervals[-1]["start_s"]
