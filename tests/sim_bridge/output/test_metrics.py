"""metrics.json: safety series, conflicts and the dictionary of the run-output format."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.output.metrics import (
    METRICS_KEYS,
    VEHICLE_KEYS,
    compute_metrics,
    conflict_intervals,
    pairwise_min_distance,
)
from sim_bridge.output.recording import RunRecord
from tests.sim_bridge.records import PARAMS, head_on


def brute_min(points: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, :, None, :] - points[:, None, :, :], axis=-1)
    n = points.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min(axis=(1, 2))


# --- metrics.json ---------------------------------------------------------------------------


def test_metrics_have_the_spec_keys_in_spec_order():
    m = compute_metrics(head_on())
    keys = list(m)
    assert set(METRICS_KEYS) <= set(keys)
    assert [k for k in keys if k in METRICS_KEYS] == list(METRICS_KEYS)
    assert keys[: len(METRICS_KEYS)] == list(METRICS_KEYS)  # the extra keys come after them
    for v in m["vehicles"]:
        assert [k for k in v if k in VEHICLE_KEYS] == list(VEHICLE_KEYS)
        assert list(v)[: len(VEHICLE_KEYS)] == list(VEHICLE_KEYS)
    assert m["schema"] == 1
    assert m["scenario"] == "headon" and m["mode"] == "batch"
    assert m["params"] == PARAMS


def test_duration_is_last_minus_first_sample_time():
    rec = head_on()
    rec = RunRecord(**{**rec.__dict__, "t_s": rec.t_s + 10.0})
    assert compute_metrics(rec)["duration_s"] == pytest.approx(100.0)


def test_min_vehicle_distance_time_and_pair():
    m = compute_metrics(head_on())
    assert m["min_vehicle_distance_m"] == pytest.approx(3.0)
    assert m["min_vehicle_distance_time_s"] == pytest.approx(50.0)
    assert m["min_vehicle_distance_pair"] == [7, 9]
    assert m["min_aux_distance_m"] == pytest.approx(5.0)


def test_separation_violations_count_samples_closer_than_r():
    # d < 4 ⇔ |t − 50| < √7/2 = 1.32 s: samples 49.0 … 51.0 at 0.5 s.
    m = compute_metrics(head_on())
    assert m["separation_violations"] == 5


def test_aux_violations_count_samples_closer_than_r_alpha():
    # d_α < 19.14 ⇔ |t − 50| < 9.24 s: samples 41.0 … 59.0 at 0.5 s.
    m = compute_metrics(head_on())
    assert m["aux_violations"] == 37


def test_step_exact_figures_replace_sampled_ones_and_sampled_are_kept():
    rec = head_on(
        separation_violations=700,
        aux_violations=3700,
        min_vehicle_distance_m=2.99,
        min_vehicle_distance_time_s=50.003,
        min_aux_distance_m=4.99,
    )
    m = compute_metrics(rec)
    assert m["separation_violations"] == 700
    assert m["aux_violations"] == 3700
    assert m["min_vehicle_distance_m"] == pytest.approx(2.99)
    assert m["min_vehicle_distance_time_s"] == pytest.approx(50.003)
    assert m["min_aux_distance_m"] == pytest.approx(4.99)
    assert m["separation_violations_sampled"] == 5
    assert m["aux_violations_sampled"] == 37
    assert m["min_vehicle_distance_sampled_m"] == pytest.approx(3.0)


def test_conflict_interval_runs_from_first_sample_inside_to_first_sample_outside():
    m = compute_metrics(head_on())
    assert m["conflicts"] == [{"start_s": 39.5, "end_s": 61.0}]
    assert m["conflict_open_at_end"] is False


def test_conflict_still_open_at_the_end_closes_at_last_sample():
    m = compute_metrics(head_on(t_end=55.0))
    assert m["conflicts"] == [{"start_s": 39.5, "end_s": 55.0}]
    assert m["conflict_open_at_end"] is True


def test_conflict_intervals_separate_and_from_the_start():
    t = np.arange(10.0)
    d = np.array([1, 1, 30, 30, 5, 30, 30, 5, 5, 5], dtype=float)
    assert conflict_intervals(t, d, 22.0) == [
        {"start_s": 0.0, "end_s": 2.0},
        {"start_s": 4.0, "end_s": 5.0},
        {"start_s": 7.0, "end_s": 9.0},
    ]
    assert conflict_intervals(t, np.full(10, 50.0), 22.0) == []


def test_a_pair_hovering_on_h_alpha_reads_as_one_conflict():
    t = np.arange(0.0, 10.0, 0.05)
    d = np.where((t >= 3.0) & (t < 7.0) & (np.arange(t.size) % 4 == 0), 21.0, 23.0)  # in for a step, out for three
    assert conflict_intervals(t, d, 22.0) == [{"start_s": 3.0, "end_s": pytest.approx(6.85)}]
    assert conflict_intervals(t, d, 22.0, clear_s=0.1)[1]["start_s"] == pytest.approx(3.2)


def test_a_conflict_clear_for_less_than_clear_s_at_the_end_is_still_open():
    t = np.arange(0.0, 10.0, 0.05)
    d = np.where((t >= 2.0) & (t < 8.5), 21.0, 23.0)
    assert conflict_intervals(t, d, 22.0) == [{"start_s": 2.0, "end_s": t[-1]}]
    assert conflict_intervals(t, d, 22.0, clear_s=1.0) == [{"start_s": 2.0, "end_s": pytest.approx(8.5)}]


@given(st.lists(st.booleans(), min_size=1, max_size=60), st.floats(0.0, 5.0))
def test_conflicts_cover_every_sample_inside_and_are_at_least_clear_s_apart(inside, clear_s):
    t = np.arange(len(inside), dtype=float)
    d = np.where(inside, 1.0, 30.0)
    conflicts = conflict_intervals(t, d, 22.0, clear_s=clear_s)
    covered = [any(c["start_s"] <= x <= c["end_s"] for c in conflicts) for x in t]
    assert all(covered[k] for k in range(len(t)) if inside[k])
    for a, b in zip(conflicts, conflicts[1:]):
        assert b["start_s"] - a["end_s"] >= clear_s
    assert all(not inside[int(c["end_s"])] or c["end_s"] == t[-1] for c in conflicts)  # each ends clear, or open


def test_converged_compares_final_tracking_error_with_r_b():
    m = compute_metrics(head_on())
    v7, v9 = m["vehicles"]
    assert v7["converged"] is True
    assert v7["final_tracking_error_m"] == pytest.approx(10 * math.exp(-10), rel=1e-3)
    assert v9["converged"] is False
    assert v9["final_tracking_error_m"] == pytest.approx(5.0)
    assert m["all_converged"] is False


def test_peak_tracking_error_and_its_time():
    v7, v9 = compute_metrics(head_on())["vehicles"]
    assert v7["peak_tracking_error_m"] == pytest.approx(10.0)
    assert v7["peak_tracking_error_time_s"] == pytest.approx(0.0)
    assert v9["peak_tracking_error_m"] == pytest.approx(5.0)


def test_time_to_converge_is_first_sample_of_final_stay_inside_r_b():
    # 10·exp(−t/10) > 2 until t = 10 ln 5 = 16.09 s; the next sample is 16.5 s.
    v7, v9 = compute_metrics(head_on())["vehicles"]
    assert v7["time_to_converge_s"] == pytest.approx(16.5)
    assert v9["time_to_converge_s"] is None


def test_aux_offset_and_turn_rate_per_vehicle():
    v7, v9 = compute_metrics(head_on())["vehicles"]
    assert v7["max_aux_offset_m"] == pytest.approx(1.0)
    assert v7["aux_offset_within_r_b"] is True
    assert v7["max_abs_turn_rate_rad_s"] == pytest.approx(0.7)
    assert v9["max_abs_turn_rate_rad_s"] == pytest.approx(0.1)
    assert v7["turn_rate_limit_rad_s"] == pytest.approx(0.8)
    assert v7["r_b_m"] == pytest.approx(2.0)


def test_realtime_factor_is_duration_over_wall_time():
    m = compute_metrics(head_on())
    assert m["wall_time_s"] == pytest.approx(4.0)
    assert m["realtime_factor"] == pytest.approx(25.0)


def test_extra_keys_are_merged_without_replacing_spec_keys():
    rec = head_on(extra={"radio": {"sent": 10, "lost": 1}, "duration_s": -1})
    m = compute_metrics(rec)
    assert m["radio"] == {"sent": 10, "lost": 1}
    assert m["duration_s"] == pytest.approx(100.0)


def test_floats_are_rounded():
    m = compute_metrics(head_on(wall_time_s=3.0))
    assert m["realtime_factor"] == 33.3333
    assert len(repr(m["vehicles"][0]["final_tracking_error_m"])) <= 14




# --- pairwise distances ---------------------------------------------------------------------


# all pairs at once (small N) and the k-d tree (large N)
@pytest.mark.parametrize("seed, half_side_m, k, n", [(1, 100, 50, 10), (2, 1000, 4, 300)])
def test_pairwise_min_distance_matches_brute_force(seed, half_side_m, k, n):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-half_side_m, half_side_m, size=(k, n, 2))
    dmin, pairs = pairwise_min_distance(pts)
    np.testing.assert_allclose(dmin, brute_min(pts))
    ks = np.arange(k)
    np.testing.assert_allclose(np.linalg.norm(pts[ks, pairs[:, 0]] - pts[ks, pairs[:, 1]], axis=1), dmin)
    assert np.all(pairs[:, 0] < pairs[:, 1])


def test_pairwise_min_distance_of_one_vehicle_is_infinite():
    dmin, pairs = pairwise_min_distance(np.zeros((5, 1, 2)))
    assert np.all(np.isinf(dmin)) and np.all(pairs == -1)


def test_pairwise_min_distance_ignores_missing_points():
    pts = np.array([[[0.0, 0.0], [np.nan, np.nan], [3.0, 4.0]]])
    dmin, pairs = pairwise_min_distance(pts)
    assert dmin[0] == pytest.approx(5.0) and list(pairs[0]) == [0, 2]

