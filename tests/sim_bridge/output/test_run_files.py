"""Run directories: timeseries.csv and metrics.json written and read back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim_bridge.output.metrics import compute_metrics
from sim_bridge.output.recording import RunRecord
from sim_bridge.output.run_files import load_run, load_timeseries, write_run_output
from tests.sim_bridge.records import head_on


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


def test_write_run_output_without_plots_writes_metrics_csv_and_index_only(tmp_path):
    write_run_output(head_on(), tmp_path / "a" / "b", plots=False)
    assert sorted(p.name for p in (tmp_path / "a" / "b").iterdir()) == [
        "index.html", "metrics.json", "timeseries.csv",
    ]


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
