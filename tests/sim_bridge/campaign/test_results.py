"""A campaign's figures (``sim_bridge/campaign/results.py``)."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from sim_bridge.campaign.results import clopper_pearson_upper, summarise, to_replay
from sim_bridge.campaign.runner import Outcome


def _outcome(index, geometry="crossing", min_sep=20.0, loss=0, excursions=0, deadlock=False, back=100.0,
             tracks_close=300.0):
    return Outcome(index, geometry, 3, min_sep, loss, 25.0, 0, 0.9 + 0.2 * bool(excursions), excursions, 50.0,
                   200.0, deadlock, back, tracks_close)


@given(st.integers(1, 100_000))
def test_with_no_event_the_upper_bound_is_the_exact_binomial_one(n):
    assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n))


@given(st.integers(1, 1000), st.data())
def test_the_upper_bound_exceeds_the_rate_seen_and_grows_with_events(n, data):
    k = data.draw(st.integers(0, n - 1))
    assert k / n < clopper_pearson_upper(k, n) <= clopper_pearson_upper(k + 1, n) <= 1.0


def test_the_summary_counts_each_kind_of_failure_and_liveness():
    outcomes = [_outcome(0), _outcome(1, loss=3, min_sep=3.0), _outcome(2, excursions=1), _outcome(3, deadlock=True, back=None),
                _outcome(4, geometry="head_on")]
    s = summarise(outcomes, 600.0, 4.0, 0.25)
    assert s["separation_losses"]["encounters"] == 1 and s["separation_losses"]["steps"] == 3
    assert s["excursions"] == {"encounters": 1, "aircraft": 1, "largest_ratio": pytest.approx(1.1)}
    assert s["deadlocks"]["encounters"] == 1 and s["resolved_share"] == 0.8
    assert s["back_on_track"]["encounters"] == 4
    assert s["aircraft_hours"] == pytest.approx(15 * 600 / 3600)
    assert s["by_geometry"]["crossing"]["encounters"] == 4
    assert s["min_separation_m"]["min"] == 3.0


def test_every_failing_encounter_is_kept_for_replay_then_the_closest_few():
    outcomes = [_outcome(i, min_sep=10.0 + i) for i in range(10)] + [_outcome(10, loss=1, min_sep=2.0)]
    chosen = to_replay(outcomes)
    assert chosen[0] == (outcomes[10], "failed")
    assert [o.index for o, why in chosen[1:]] == [0, 1, 2, 3, 4]


def test_back_on_track_percentiles_over_all_encounters_count_those_never_back_as_latest():
    backs = [float(t) for t in range(1, 20)] + [None]  # 19 back at 1..19 s, one never
    s = summarise([_outcome(i, back=b) for i, b in enumerate(backs)], 600.0, 4.0, 0.25)
    assert s["back_on_track"]["all_s"] == {"p50": 10.0, "p95": 19.0}
    s = summarise([_outcome(i, back=b) for i, b in enumerate(backs[:17] + [None] * 3)], 600.0, 4.0, 0.25)
    assert s["back_on_track"]["all_s"]["p95"] is None


def test_liveness_is_judged_only_where_the_desired_tracks_were_apart_at_the_end():
    outcomes = [_outcome(0, deadlock=True, back=None, tracks_close=590.0),  # the tracks conflict until the end
                _outcome(1, deadlock=True, back=None, tracks_close=400.0),
                _outcome(2, tracks_close=None), _outcome(3, tracks_close=450.0)]
    live = summarise(outcomes, 600.0, 4.0, 0.25)["liveness"]
    assert live["encounters"] == 3
    assert live["deadlocks"]["encounters"] == 1 and live["resolved_share"] == pytest.approx(2 / 3)
    assert live["back_on_track"]["encounters"] == 2
