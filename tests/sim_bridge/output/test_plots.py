"""The three figures of a run (docs/run-output.md; after the paper's Figs. 5-7)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sim_bridge.output import plots
from sim_bridge.output.metrics import compute_metrics
from sim_bridge.output.recording import RunRecord
from sim_bridge.output.run_files import write_run_output

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("trajectories.png", "separation.png", "tracking_error.png")
PARAMS = {"R_m": 40, "r_m": 4, "r_alpha_m": 19.14, "R_alpha_m": 24.86,
          "h_alpha_m": 22.0, "sigma": 0.1, "law": "eq23"}


def crossing(n: int, k: int = 300, t_end: float = 150.0) -> RunRecord:
    """``n`` vehicles on a circle of radius 100 m flying through its centre at 1.5 m/s.

    Auxiliaries swerve clockwise near the centre; the vehicles lag their auxiliaries; the
    desired points fly the straight diameters.
    """
    t = np.linspace(0.0, t_end, k)
    ang = 2 * np.pi * np.arange(n) / n
    u = np.stack([np.cos(ang), np.sin(ang)], -1)  # (n, 2)
    s = (-100.0 + 1.5 * t)[:, None, None]
    des = s * u[None]
    swerve = 30.0 * np.exp(-(((t - 67.0) / 20.0) ** 2))[:, None, None]
    perp = np.stack([u[:, 1], -u[:, 0]], -1)[None]
    aux = des + swerve * perp
    pos = aux + 2.0 * np.stack([np.cos(0.2 * t), np.sin(0.2 * t)], -1)[:, None, :]
    heading = np.broadcast_to(ang[None] + np.pi, (k, n)).copy()
    om = 0.2 * np.sin(0.1 * t)[:, None] * np.ones((1, n))
    return RunRecord(
        scenario=f"crossing{n}", mode="swarm", step_s=0.1, params=PARAMS,
        ids=np.arange(1, n + 1), r_b_m=np.where(np.arange(n) < n // 2, 6.75, 5.5),
        turn_rate_limit_rad_s=np.full(n, 0.5), t_s=t, position_m=pos, heading_rad=heading,
        aux_position_m=aux, desired_position_m=des, turn_rate_rad_s=om, wall_time_s=1.0,
    )


def assert_png(path, min_bytes=10_000):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert len(data) > min_bytes, f"{path.name} is only {len(data)} bytes"


@pytest.mark.parametrize("n", [2, 50])
def test_run_output_writes_three_valid_pngs(tmp_path, n):
    write_run_output(crossing(n), tmp_path, plots=True)
    for name in FIGURES:
        assert_png(tmp_path / name)


@pytest.mark.parametrize(
    "draw", [plots.plot_trajectories, plots.plot_separation, plots.plot_tracking_error]
)
def test_each_figure_is_fast_for_a_long_eight_vehicle_run(tmp_path, draw):
    rec = crossing(8, k=6000, t_end=600.0)
    draw(rec, tmp_path / "f.png")
    assert_png(tmp_path / "f.png")


@pytest.mark.slow
def test_figures_for_a_thousand_vehicles_take_reasonable_time(tmp_path):
    rec = crossing(1000, k=40)
    write_run_output(rec, tmp_path, plots=True)
    for name in FIGURES:
        assert_png(tmp_path / name)


@pytest.mark.slow
def test_single_vehicle_and_single_sample_records_still_plot(tmp_path):
    one = crossing(1)
    write_run_output(one, tmp_path / "one")
    two = crossing(3, k=1)
    write_run_output(two, tmp_path / "two")
    for d in ("one", "two"):
        for name in FIGURES:
            assert (tmp_path / d / name).read_bytes()[:8] == PNG_MAGIC


def test_trajectories_accept_an_explicit_split_and_end(tmp_path):
    plots.plot_trajectories(crossing(8), tmp_path / "t.png", split_s=90.0, end_s=120.0)
    assert_png(tmp_path / "t.png")


def test_large_swarms_draw_an_evenly_spaced_subset_of_twenty():
    sel = plots.select_vehicles(1000)
    assert len(sel) == plots.MAX_VEHICLES_DRAWN == 20
    assert sel[0] == 0 and sel[-1] == 999 and np.all(np.diff(sel) > 0)
    assert list(plots.select_vehicles(8)) == list(range(8))


@pytest.mark.parametrize("n", [8, 20, 1000])
def test_colours_of_the_drawn_vehicles_are_distinct(n):
    c = plots.vehicle_colors(n)
    assert c.shape == (n, 4)
    drawn = c[plots.select_vehicles(n)]
    assert len({tuple(np.round(x, 6)) for x in drawn}) == len(drawn)


def test_default_split_is_end_of_first_conflict_else_midpoint():
    rec = crossing(8)
    conflicts = compute_metrics(rec)["conflicts"]
    assert conflicts
    assert plots.default_split_time(rec) == pytest.approx(conflicts[0]["end_s"], abs=1e-6)
    calm = RunRecord(**{**rec.__dict__, "params": {**PARAMS, "h_alpha_m": 0.0}})
    assert plots.default_split_time(calm) == pytest.approx(75.0)


def test_a_large_swarms_tracking_error_draws_its_first_samples_before_any_truth_without_a_warning(tmp_path):
    record = crossing(25, k=40)
    record.position_m[:3] = np.nan  # a swarm run's first samples: no SITL's truth has come yet
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plots.plot_tracking_error(record, tmp_path / "e.png")
    assert_png(tmp_path / "e.png", min_bytes=5_000)
