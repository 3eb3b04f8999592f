"""Run directories: ``metrics.json``, ``timeseries.csv`` and the figures, written and read back.

:func:`write_run_output` writes a :class:`~sim_bridge.output.recording.RunRecord` into an output
directory (with ``index.html``, ``sim_bridge/output/run_index.py``); :func:`load_run` and :func:`load_timeseries` read one back.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sim_bridge.output import plots as figures
from sim_bridge.output.metrics import compute_metrics, intruder_figures, safety_series
from sim_bridge.output.recording import RunRecord
from sim_bridge.output.run_index import write_run_index

__all__ = [
    "write_run_output",
    "write_timeseries",
    "load_timeseries",
    "load_run",
    "TIMESERIES_COLUMNS",
]

#: Columns of ``timeseries.csv``, in order.
TIMESERIES_COLUMNS = (
    "t_s",
    "id",
    "x_m",
    "y_m",
    "heading_rad",
    "aux_x_m",
    "aux_y_m",
    "desired_x_m",
    "desired_y_m",
    "turn_rate_rad_s",
    "tracking_error_m",
    "aux_offset_m",
)
_TIMESERIES_FMT = (
    "%.6f",  # t_s
    "%d",  # id
    "%.4f",
    "%.4f",  # x, y
    "%.6f",  # heading
    "%.4f",
    "%.4f",  # aux
    "%.4f",
    "%.4f",  # desired
    "%.6f",  # turn rate
    "%.4f",  # tracking error
    "%.4f",  # aux offset
)


def write_timeseries(record: RunRecord, path: str | os.PathLike) -> None:
    """``timeseries.csv``: one row per vehicle per sample, sample-major."""
    k, n = record.n_samples, record.n_vehicles
    cols = [
        np.repeat(record.t_s, n),
        np.tile(record.ids.astype(float), k),
        record.position_m[..., 0].ravel(),
        record.position_m[..., 1].ravel(),
        record.heading_rad.ravel(),
        record.aux_position_m[..., 0].ravel(),
        record.aux_position_m[..., 1].ravel(),
        record.desired_position_m[..., 0].ravel(),
        record.desired_position_m[..., 1].ravel(),
        record.turn_rate_rad_s.ravel(),
        record.tracking_error_m().ravel(),
        record.aux_offset_m().ravel(),
    ]
    table = np.column_stack(cols) if k * n else np.empty((0, len(cols)))
    with open(path, "w", newline="") as fh:
        np.savetxt(
            fh,
            table,
            fmt=list(_TIMESERIES_FMT),
            delimiter=",",
            header=",".join(TIMESERIES_COLUMNS),
            comments="",
        )


def write_run_output(
    record: RunRecord, out_dir: str | os.PathLike, *, plots: bool = True, intruders=(),
    intruder_safe_distance_m: float | None = None,
) -> dict:
    """Write ``metrics.json``, ``timeseries.csv``, (optionally) the three figures, and last
    ``index.html``, which shows them and links every other file already in ``out_dir``.
    ``intruders``: the scenario's ``[[intruders]]``, judged against ``intruder_safe_distance_m``
    (metrics.json ``intruders``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    series = safety_series(record)
    metrics = compute_metrics(record, series)
    if intruders:
        metrics["intruders"] = intruder_figures(record, intruders, intruder_safe_distance_m)
    with open(out / "metrics.json", "w") as fh:
        json.dump(metrics, fh, indent=2, allow_nan=False)
        fh.write("\n")
    write_timeseries(record, out / "timeseries.csv")
    if plots:
        figures.plot_trajectories(record, out / "trajectories.png", series=series)
        figures.plot_separation(record, out / "separation.png", series=series)
        figures.plot_tracking_error(record, out / "tracking_error.png", series=series)
    write_run_index(out, metrics)
    return metrics


def load_timeseries(
    path: str | os.PathLike, metrics: dict | str | os.PathLike | None = None
) -> RunRecord:
    """Read a ``timeseries.csv`` back into a :class:`RunRecord`.

    Run-level data that the CSV does not carry (scenario, mode, step, params, ``r_b``, turn
    rate limits, wall time) come from ``metrics`` (a dict or a path); by default from the
    ``metrics.json`` next to the CSV when there is one. Missing rows become NaN.
    """
    path = Path(path)
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    col = {name: i for i, name in enumerate(header)}
    missing = [c for c in TIMESERIES_COLUMNS[:10] if c not in col]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[0] == 0:
        data = np.empty((0, len(header)))

    t_all = data[:, col["t_s"]]
    id_all = data[:, col["id"]].astype(np.int64)
    t_s, kidx = np.unique(t_all, return_inverse=True)
    # Vehicle order: as first seen in the file.
    uniq, first, inv = np.unique(id_all, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    ids = uniq[order]
    rank = np.empty_like(order)
    rank[order] = np.arange(order.shape[0])
    nidx = rank[inv.reshape(-1)]
    k, n = t_s.shape[0], ids.shape[0]

    def grid(*names: str) -> np.ndarray:
        shape = (k, n, len(names)) if len(names) > 1 else (k, n)
        arr = np.full(shape, np.nan)
        vals = data[:, [col[c] for c in names]] if len(names) > 1 else data[:, col[names[0]]]
        arr[kidx, nidx] = vals
        return arr

    if metrics is None and (path.parent / "metrics.json").exists():
        metrics = path.parent / "metrics.json"
    if metrics is not None and not isinstance(metrics, dict):
        with open(metrics) as fh:
            metrics = json.load(fh)
    metrics = metrics or {}
    by_id = {v["id"]: v for v in metrics.get("vehicles", [])}

    def per_vehicle(key: str) -> np.ndarray:
        return np.array(
            [
                np.nan if by_id.get(int(i), {}).get(key) is None else by_id[int(i)][key]
                for i in ids
            ],
            dtype=float,
        )

    return RunRecord(
        scenario=metrics.get("scenario", path.parent.name),
        mode=metrics.get("mode", "batch"),
        step_s=float(metrics.get("step_s") or (np.median(np.diff(t_s)) if k > 1 else 0.0)),
        params=metrics.get("params", {}),
        ids=ids,
        r_b_m=per_vehicle("r_b_m"),
        turn_rate_limit_rad_s=per_vehicle("turn_rate_limit_rad_s"),
        t_s=t_s,
        position_m=grid("x_m", "y_m"),
        heading_rad=grid("heading_rad"),
        aux_position_m=grid("aux_x_m", "aux_y_m"),
        desired_position_m=grid("desired_x_m", "desired_y_m"),
        turn_rate_rad_s=grid("turn_rate_rad_s"),
        wall_time_s=float(metrics.get("wall_time_s") or 0.0),
    )


def load_run(out_dir: str | os.PathLike) -> tuple[RunRecord, dict]:
    """Read a run directory back: ``(record, metrics)``."""
    out = Path(out_dir)
    with open(out / "metrics.json") as fh:
        metrics = json.load(fh)
    return load_timeseries(out / "timeseries.csv", metrics), metrics
