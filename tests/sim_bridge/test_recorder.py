"""Run records, metrics.json and timeseries.csv (the contract of RUN_OUTPUT.md)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sim_bridge.recorder import (
    RunRecord,
    RunRecorder,
    compute_metrics,
    conflict_intervals,
    load_run,
    load_timeseries,
    pairwise_min_distance,
    write_run_output,
)

PARAMS = {
    "R_m": 40,
    "r_m": 4,
    "r_alpha_m": 19.14,
    "R_alpha_m": 24.86,
    "h_alpha_m": 22.0,
    "sigma": 0.1,
    "law": "eq23",
}

# The keys RUN_OUTPUT.md requires, in its order.
SPEC_KEYS = [
    "schema",
    "scenario",
    "mode",
    "duration_s",
    "step_s",
    "params",
    "min_vehicle_distance_m",
    "min_vehicle_distance_time_s",
    "min_aux_distance_m",
    "separation_violations",
    "aux_violations",
    "vehicles",
    "all_converged",
    "conflicts",
    "wall_time_s",
    "realtime_factor",
]
SPEC_VEHICLE_KEYS = [
    "id",
    "max_aux_offset_m",
    "r_b_m",
    "max_abs_turn_rate_rad_s",
    "turn_rate_limit_rad_s",
    "peak_tracking_error_m",
    "final_tracking_error_m",
    "converged",
]


def head_on(t_end: float = 100.0, dt: float = 0.5, **kw) -> RunRecord:
    """Two vehicles on parallel lines 3 m apart flying at each other at 1 m/s.

    Vehicle 7: x = −50 + t, y = 0; vehicle 9: x = 50 − t, y = 3. Closest approach 3 m at t = 50.
    Auxiliaries sit 1 m outside each vehicle (y = −1 and y = 4): closest approach 5 m at t = 50,
    inside h_alpha = 22 m while |100 − 2t| < √459, i.e. |t − 50| < 10.71 s.
    Vehicle 7's desired point leads it by 10·exp(−t/10) m (converges); vehicle 9's sits 5 m
    to the side all along (never within r_b = 2 m).
    """
    t = np.arange(0.0, t_end + 1e-9, dt)
    k = t.shape[0]
    pos = np.zeros((k, 2, 2))
    pos[:, 0, 0] = -50.0 + t
    pos[:, 1, 0] = 50.0 - t
    pos[:, 1, 1] = 3.0
    aux = pos.copy()
    aux[:, 0, 1] -= 1.0
    aux[:, 1, 1] += 1.0
    des = pos.copy()
    des[:, 0, 0] += 10.0 * np.exp(-t / 10.0)
    des[:, 1, 1] += 5.0
    heading = np.zeros((k, 2))
    heading[:, 1] = math.pi
    om = np.full((k, 2), 0.1)
    if k > 20:
        om[20, 0] = -0.7
    args = dict(
        scenario="headon",
        mode="batch",
        step_s=0.01,
        params=PARAMS,
        ids=np.array([7, 9]),
        r_b_m=np.array([2.0, 2.0]),
        turn_rate_limit_rad_s=np.array([0.8, 0.8]),
        t_s=t,
        position_m=pos,
        heading_rad=heading,
        aux_position_m=aux,
        desired_position_m=des,
        turn_rate_rad_s=om,
        wall_time_s=4.0,
    )
    args.update(kw)
    return RunRecord(**args)


def brute_min(points: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, :, None, :] - points[:, None, :, :], axis=-1)
    n = points.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min(axis=(1, 2))


# --- metrics.json ---------------------------------------------------------------------------


def test_metrics_have_the_spec_keys_in_spec_order():
    m = compute_metrics(head_on())
    keys = list(m)
    assert set(SPEC_KEYS) <= set(keys)
    assert [k for k in keys if k in SPEC_KEYS] == SPEC_KEYS
    for v in m["vehicles"]:
        assert [k for k in v if k in SPEC_VEHICLE_KEYS] == SPEC_VEHICLE_KEYS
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


def test_metrics_json_has_no_nan_even_for_one_vehicle_with_gaps(tmp_path):
    rec = head_on()
    d = rec.__dict__
    one = RunRecord(
        **{
            **d,
            "ids": d["ids"][:1],
            "r_b_m": d["r_b_m"][:1],
            "turn_rate_limit_rad_s": np.array([np.nan]),
            "position_m": d["position_m"][:, :1].copy(),
            "heading_rad": d["heading_rad"][:, :1],
            "aux_position_m": d["aux_position_m"][:, :1],
            "desired_position_m": d["desired_position_m"][:, :1],
            "turn_rate_rad_s": np.full((rec.n_samples, 1), np.nan),
            "wall_time_s": 0.0,
            "extra": {"bad": float("inf")},
        }
    )
    one.position_m[3] = np.nan
    m = write_run_output(one, tmp_path, plots=False)
    text = (tmp_path / "metrics.json").read_text()

    def refuse(name):
        raise AssertionError(f"non-finite constant {name} in metrics.json")

    parsed = json.loads(text, parse_constant=refuse)
    assert parsed == m
    assert m["min_vehicle_distance_m"] is None
    assert m["min_vehicle_distance_pair"] is None
    assert m["realtime_factor"] is None
    assert m["vehicles"][0]["max_abs_turn_rate_rad_s"] is None
    assert m["bad"] is None


def test_floats_are_rounded():
    m = compute_metrics(head_on(wall_time_s=3.0))
    assert m["realtime_factor"] == 33.3333
    assert len(repr(m["vehicles"][0]["final_tracking_error_m"])) <= 14


# --- pairwise distances ---------------------------------------------------------------------


def test_pairwise_min_distance_matches_brute_force_for_small_n():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-100, 100, size=(50, 10, 2))
    dmin, pairs = pairwise_min_distance(pts)
    np.testing.assert_allclose(dmin, brute_min(pts))
    k = np.arange(50)
    np.testing.assert_allclose(np.linalg.norm(pts[k, pairs[:, 0]] - pts[k, pairs[:, 1]], axis=1), dmin)
    assert np.all(pairs[:, 0] < pairs[:, 1])


def test_pairwise_min_distance_matches_brute_force_for_large_n():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1000, 1000, size=(4, 300, 2))
    dmin, pairs = pairwise_min_distance(pts)
    np.testing.assert_allclose(dmin, brute_min(pts))
    k = np.arange(4)
    np.testing.assert_allclose(np.linalg.norm(pts[k, pairs[:, 0]] - pts[k, pairs[:, 1]], axis=1), dmin)


def test_pairwise_min_distance_of_one_vehicle_is_infinite():
    dmin, pairs = pairwise_min_distance(np.zeros((5, 1, 2)))
    assert np.all(np.isinf(dmin)) and np.all(pairs == -1)


def test_pairwise_min_distance_ignores_missing_points():
    pts = np.array([[[0.0, 0.0], [np.nan, np.nan], [3.0, 4.0]]])
    dmin, pairs = pairwise_min_distance(pts)
    assert dmin[0] == pytest.approx(5.0) and list(pairs[0]) == [0, 2]


# --- recorder -------------------------------------------------------------------------------


@pytest.mark.parametrize("n_samples", [None, 3, 1000])
def test_recorder_builds_the_record_it_was_fed(n_samples):
    ref = head_on()
    rec = RunRecorder(
        scenario=ref.scenario, mode=ref.mode, step_s=ref.step_s, params=ref.params,
        ids=ref.ids, r_b_m=ref.r_b_m, turn_rate_limit_rad_s=ref.turn_rate_limit_rad_s,
        n_samples=n_samples,
    )
    for k in range(ref.n_samples):
        rec.append(
            ref.t_s[k], ref.position_m[k], ref.heading_rad[k], ref.aux_position_m[k],
            ref.desired_position_m[k], ref.turn_rate_rad_s[k],
        )
    assert len(rec) == ref.n_samples
    out = rec.finish(wall_time_s=4.0, separation_violations=2, extra={"x": 1})
    for name in ("t_s", "position_m", "heading_rad", "aux_position_m",
                 "desired_position_m", "turn_rate_rad_s", "ids", "r_b_m"):
        np.testing.assert_array_equal(getattr(out, name), getattr(ref, name))
    assert out.separation_violations == 2 and out.extra == {"x": 1}
    assert compute_metrics(out)["conflicts"] == compute_metrics(ref)["conflicts"]


def test_record_rejects_wrong_shapes_and_modes():
    with pytest.raises(ValueError):
        head_on(heading_rad=np.zeros((3, 2)))
    with pytest.raises(ValueError):
        head_on(mode="sitl")


# --- files ----------------------------------------------------------------------------------


def test_timeseries_csv_header_and_one_row_per_vehicle_per_sample(tmp_path):
    rec = head_on()
    write_run_output(rec, tmp_path / "run", plots=False)
    lines = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:10] == [
        "t_s", "id", "x_m", "y_m", "heading_rad", "aux_x_m", "aux_y_m",
        "desired_x_m", "desired_y_m", "turn_rate_rad_s",
    ]
    assert {"tracking_error_m", "aux_offset_m"} <= set(header)
    assert len(lines) - 1 == rec.n_samples * rec.n_vehicles
    first = dict(zip(header, lines[1].split(",")))
    assert float(first["x_m"]) == -50.0 and int(first["id"]) == 7
    assert float(first["tracking_error_m"]) == pytest.approx(10.0)


def test_run_directory_round_trips(tmp_path):
    rec = head_on()
    m = write_run_output(rec, tmp_path, plots=False)
    back, m2 = load_run(tmp_path)
    assert m2 == m
    assert back.scenario == rec.scenario and back.mode == rec.mode and back.params == rec.params
    np.testing.assert_array_equal(back.ids, rec.ids)
    np.testing.assert_allclose(back.t_s, rec.t_s)
    for name in ("position_m", "heading_rad", "aux_position_m", "desired_position_m",
                 "turn_rate_rad_s"):
        np.testing.assert_allclose(getattr(back, name), getattr(rec, name), atol=1e-4)
    np.testing.assert_allclose(back.r_b_m, rec.r_b_m)
    np.testing.assert_allclose(back.turn_rate_limit_rad_s, rec.turn_rate_limit_rad_s)
    again = compute_metrics(back)
    for key in ("min_vehicle_distance_m", "separation_violations", "aux_violations",
                "conflicts", "all_converged"):
        assert again[key] == m[key]


def test_load_timeseries_without_metrics_fills_missing_rows_with_nan(tmp_path):
    rec = head_on(t_end=2.0)
    write_run_output(rec, tmp_path, plots=False)
    lines = (tmp_path / "timeseries.csv").read_text().splitlines()
    csv = tmp_path / "other" / "t.csv"
    csv.parent.mkdir()
    csv.write_text("\n".join(lines[:6] + lines[7:]) + "\n")  # drop vehicle 9 at t = 1.0
    back = load_timeseries(csv)
    assert back.n_samples == 5 and list(back.ids) == [7, 9]
    assert np.isnan(back.position_m[2, 1]).all()
    assert back.position_m[2, 0, 0] == pytest.approx(-49.0)


def test_write_run_output_without_plots_writes_metrics_and_csv_only(tmp_path):
    write_run_output(head_on(), tmp_path / "a" / "b", plots=False)
    assert sorted(p.name for p in (tmp_path / "a" / "b").iterdir()) == [
        "metrics.json", "timeseries.csv",
    ]
