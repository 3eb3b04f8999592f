"""What a simulation run produced, and the files every run writes.

A simulator (``swarm-sim batch`` in-process, or ``swarm-sim run`` with SITL vehicles) fills a
:class:`RunRecorder` once per recorded sample and turns it into a :class:`RunRecord`.
:func:`compute_metrics` reduces a record to the ``metrics.json`` dictionary of
the run-output format (README, "Run output"); :func:`write_run_output` writes ``metrics.json``,
``timeseries.csv`` and the three figures into an output directory.

All positions are East-North metres in the swarm frame; arrays are indexed ``[sample, vehicle]``.
Safety thresholds are read from ``record.params`` (``R_m``, ``r_m``, ``r_alpha_m``, ``h_alpha_m``).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "RunRecord",
    "RunRecorder",
    "SafetySeries",
    "pairwise_min_distance",
    "safety_series",
    "conflict_intervals",
    "compute_metrics",
    "write_run_output",
    "write_timeseries",
    "with_extra",
    "load_timeseries",
    "load_run",
    "TIMESERIES_COLUMNS",
    "METRICS_KEYS",
    "VEHICLE_KEYS",
]

SCHEMA_VERSION = 1

#: Top-level keys required by RUN_OUTPUT.md, in its order.
METRICS_KEYS = (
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
)

#: Per-vehicle keys required by RUN_OUTPUT.md, in its order.
VEHICLE_KEYS = (
    "id",
    "max_aux_offset_m",
    "r_b_m",
    "max_abs_turn_rate_rad_s",
    "turn_rate_limit_rad_s",
    "peak_tracking_error_m",
    "final_tracking_error_m",
    "converged",
)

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

# Remark 4.1 starts the auxiliary exactly r_B away: allow round-off on that boundary.
_LENGTH_TOL_M = 1e-6

# Up to this many vehicles, pairwise distances are computed over all pairs at once.
_ALL_PAIRS_MAX_N = 64
# Number of pair distances evaluated per chunk (bounds memory for long runs).
_PAIR_CHUNK = 2_000_000


# --------------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """Everything a run produced, sampled at times ``t_s``.

    Array shapes: ``N`` vehicles, ``K`` samples. ``position_m``, ``aux_position_m`` and
    ``desired_position_m`` are ``(K, N, 2)`` (East, North); ``heading_rad`` and
    ``turn_rate_rad_s`` are ``(K, N)``; ``ids``, ``r_b_m`` and ``turn_rate_limit_rad_s`` are
    ``(N,)``. Missing values (a vehicle with no report at a sample) may be NaN.

    The optional safety figures are what a simulator counted at every integration step; when
    given they replace the sample-based figures in the metrics (which are then reported under
    ``*_sampled`` keys as well).
    """

    scenario: str
    mode: str
    step_s: float
    params: dict
    ids: np.ndarray
    r_b_m: np.ndarray
    turn_rate_limit_rad_s: np.ndarray
    t_s: np.ndarray
    position_m: np.ndarray
    heading_rad: np.ndarray
    aux_position_m: np.ndarray
    desired_position_m: np.ndarray
    turn_rate_rad_s: np.ndarray
    wall_time_s: float
    separation_violations: int | None = None
    aux_violations: int | None = None
    min_vehicle_distance_m: float | None = None
    min_vehicle_distance_time_s: float | None = None
    min_aux_distance_m: float | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        ids = np.asarray(self.ids).astype(np.int64).reshape(-1)
        n = ids.shape[0]
        put("ids", ids)
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        k = t.shape[0]
        put("t_s", t)
        for name in ("r_b_m", "turn_rate_limit_rad_s"):
            arr = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()
            put(name, arr)
        for name in ("position_m", "aux_position_m", "desired_position_m"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (k, n, 2):
                raise ValueError(f"{name} has shape {arr.shape}, expected {(k, n, 2)}")
            put(name, arr)
        for name in ("heading_rad", "turn_rate_rad_s"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (k, n):
                raise ValueError(f"{name} has shape {arr.shape}, expected {(k, n)}")
            put(name, arr)
        if self.mode not in ("batch", "swarm"):
            raise ValueError(f"mode must be 'batch' or 'swarm', not {self.mode!r}")
        if k > 1 and np.any(np.diff(t) < 0):
            raise ValueError("t_s must be non-decreasing")
        put("params", dict(self.params))
        put("extra", dict(self.extra))

    @property
    def n_vehicles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.n_samples else 0.0

    def tracking_error_m(self) -> np.ndarray:
        """``‖z^d_i − z_i‖`` per sample and vehicle, ``(K, N)``."""
        d = self.desired_position_m - self.position_m
        return np.hypot(d[..., 0], d[..., 1])

    def aux_offset_m(self) -> np.ndarray:
        """``‖z_i − z^α_i‖`` per sample and vehicle, ``(K, N)``."""
        d = self.position_m - self.aux_position_m
        return np.hypot(d[..., 0], d[..., 1])

    def param(self, key: str, default: float | None = None) -> float | None:
        value = self.params.get(key, default)
        return None if value is None else float(value)


class RunRecorder:
    """Collects one sample per call and builds a :class:`RunRecord`.

    ``n_samples`` preallocates storage when the number of samples is known; otherwise the
    buffers grow geometrically. ``wall_time_s`` defaults to the time since construction.
    """

    def __init__(
        self,
        *,
        scenario: str,
        mode: str,
        step_s: float,
        params: dict,
        ids,
        r_b_m,
        turn_rate_limit_rad_s,
        n_samples: int | None = None,
    ) -> None:
        self.scenario = scenario
        self.mode = mode
        self.step_s = float(step_s)
        self.params = dict(params)
        self.ids = np.asarray(ids).astype(np.int64).reshape(-1)
        n = self.ids.shape[0]
        self.r_b_m = np.broadcast_to(np.asarray(r_b_m, dtype=float), (n,)).copy()
        self.turn_rate_limit_rad_s = np.broadcast_to(
            np.asarray(turn_rate_limit_rad_s, dtype=float), (n,)
        ).copy()
        self._n = n
        self._k = 0
        self._alloc(max(int(n_samples) if n_samples else 256, 1))
        self._started = time.perf_counter()

    def _alloc(self, capacity: int) -> None:
        n = self._n
        new = {
            "t": np.full(capacity, np.nan),
            "pos": np.full((capacity, n, 2), np.nan),
            "hdg": np.full((capacity, n), np.nan),
            "aux": np.full((capacity, n, 2), np.nan),
            "des": np.full((capacity, n, 2), np.nan),
            "om": np.full((capacity, n), np.nan),
        }
        if getattr(self, "_buf", None) is not None:
            for key, arr in self._buf.items():
                new[key][: self._k] = arr[: self._k]
        self._buf = new
        self._capacity = capacity

    def __len__(self) -> int:
        return self._k

    def append(self, t_s: float, position, heading, aux, desired, turn_rate) -> None:
        """Record one sample: positions ``(N, 2)``, heading and turn rate ``(N,)``."""
        if self._k == self._capacity:
            self._alloc(2 * self._capacity)
        k = self._k
        b = self._buf
        b["t"][k] = t_s
        b["pos"][k] = position
        b["hdg"][k] = heading
        b["aux"][k] = aux
        b["des"][k] = desired
        b["om"][k] = turn_rate
        self._k = k + 1

    def finish(self, *, wall_time_s: float | None = None, **optional: Any) -> RunRecord:
        """Build the record. ``optional`` takes the step-exact safety figures and ``extra``."""
        if wall_time_s is None:
            wall_time_s = time.perf_counter() - self._started
        k = self._k
        b = self._buf
        return RunRecord(
            scenario=self.scenario,
            mode=self.mode,
            step_s=self.step_s,
            params=self.params,
            ids=self.ids,
            r_b_m=self.r_b_m,
            turn_rate_limit_rad_s=self.turn_rate_limit_rad_s,
            t_s=b["t"][:k].copy(),
            position_m=b["pos"][:k].copy(),
            heading_rad=b["hdg"][:k].copy(),
            aux_position_m=b["aux"][:k].copy(),
            desired_position_m=b["des"][:k].copy(),
            turn_rate_rad_s=b["om"][:k].copy(),
            wall_time_s=float(wall_time_s),
            **optional,
        )


# --------------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------------


def pairwise_min_distance(points) -> tuple[np.ndarray, np.ndarray]:
    """Smallest pairwise distance at each sample.

    ``points`` is ``(K, N, 2)``. Returns ``(dmin, pairs)``: ``dmin`` is ``(K,)`` (``+inf`` when
    fewer than two finite points exist at a sample) and ``pairs`` is ``(K, 2)`` vehicle indices
    ``i < j`` of the closest pair (``-1`` where undefined). Non-finite points are ignored.
    Exact: all pairs for small ``N``, a k-d tree nearest-neighbour query otherwise.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[-1] != 2:
        raise ValueError(f"points must be (K, N, 2), got {pts.shape}")
    k, n, _ = pts.shape
    dmin = np.full(k, np.inf)
    pairs = np.full((k, 2), -1, dtype=np.int64)
    if n < 2 or k == 0:
        return dmin, pairs
    if n <= _ALL_PAIRS_MAX_N:
        ii, jj = np.triu_indices(n, 1)
        chunk = max(1, _PAIR_CHUNK // ii.shape[0])
        for s in range(0, k, chunk):
            p = pts[s : s + chunk]
            d = p[:, ii, :] - p[:, jj, :]
            dist = np.hypot(d[..., 0], d[..., 1])
            dist[~np.isfinite(dist)] = np.inf
            am = np.argmin(dist, axis=1)
            dm = dist[np.arange(dist.shape[0]), am]
            dmin[s : s + chunk] = dm
            ok = np.isfinite(dm)
            pairs[s : s + chunk][ok, 0] = ii[am[ok]]
            pairs[s : s + chunk][ok, 1] = jj[am[ok]]
        return dmin, pairs

    from scipy.spatial import cKDTree

    for s in range(k):
        p = pts[s]
        valid = np.flatnonzero(np.all(np.isfinite(p), axis=1))
        if valid.shape[0] < 2:
            continue
        q = p[valid]
        dist, idx = cKDTree(q).query(q, k=2)
        nn = dist[:, 1]
        a = int(np.argmin(nn))
        b = int(idx[a, 1])
        i, j = sorted((int(valid[a]), int(valid[b])))
        dmin[s] = nn[a]
        pairs[s] = (i, j)
    return dmin, pairs


class SafetySeries(NamedTuple):
    """Per-sample minimum pairwise distances of a record."""

    vehicle_m: np.ndarray  # (K,)
    vehicle_pair: np.ndarray  # (K, 2) vehicle indices
    aux_m: np.ndarray  # (K,)
    aux_pair: np.ndarray  # (K, 2)


def safety_series(record: RunRecord) -> SafetySeries:
    """Minimum pairwise vehicle and auxiliary distance at every sample."""
    dv, pv = pairwise_min_distance(record.position_m)
    da, pa = pairwise_min_distance(record.aux_position_m)
    return SafetySeries(dv, pv, da, pa)


def conflict_intervals(t_s, aux_min_m, h_alpha_m: float) -> list[dict]:
    """Intervals during which some auxiliary pair was inside ``h_alpha`` (``d < h_alpha``).

    From samples: an interval starts at the first sample in conflict and ends at the first
    sample at which no pair is inside any more; one still open at the end of the record ends
    at the last sample.
    """
    t = np.asarray(t_s, dtype=float)
    inside = np.asarray(aux_min_m, dtype=float) < h_alpha_m
    if t.shape[0] == 0 or not inside.any():
        return []
    edges = np.diff(inside.astype(np.int8))
    starts = list(np.flatnonzero(edges == 1) + 1)
    ends = list(np.flatnonzero(edges == -1) + 1)
    if inside[0]:
        starts.insert(0, 0)
    out = []
    for n_, s in enumerate(starts):
        e = ends[n_] if n_ < len(ends) else t.shape[0] - 1
        out.append({"start_s": float(t[s]), "end_s": float(t[e])})
    return out


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------


def _sig(x: Any, digits: int = 6) -> float | None:
    """Round to ``digits`` significant digits; ``None`` for missing or non-finite values."""
    if x is None:
        return None
    x = float(x)
    if not math.isfinite(x):
        return None
    if x == 0.0:
        return 0.0
    return float(f"{x:.{digits}g}")


def _time(x: Any) -> float | None:
    """Times keep microsecond resolution whatever their magnitude."""
    if x is None:
        return None
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


def _jsonable(obj: Any) -> Any:
    """Plain JSON types; NaN/inf become ``None``; numpy scalars and arrays are converted."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _nanmax(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else float("nan")


def _time_to_converge(t: np.ndarray, err: np.ndarray, r_b: float) -> float | None:
    """First time after which the tracking error stayed within ``r_b`` to the end."""
    ok = np.isfinite(err)
    if not ok.any():
        return None
    tt, ee = t[ok], err[ok]
    if ee[-1] > r_b:
        return None
    above = np.flatnonzero(ee > r_b)
    return float(tt[0]) if above.size == 0 else float(tt[above[-1] + 1])


def compute_metrics(record: RunRecord, series: SafetySeries | None = None) -> dict:
    """The ``metrics.json`` dictionary of a run (RUN_OUTPUT.md, schema 1, plus extra keys)."""
    if record.n_samples == 0:
        raise ValueError("record has no samples")
    if series is None:
        series = safety_series(record)
    t = record.t_s
    ids = record.ids
    r = record.param("r_m")
    r_alpha = record.param("r_alpha_m")
    h_alpha = record.param("h_alpha_m")
    duration = record.duration_s

    # Vehicle separation (sample-based, then step-exact figures where the simulator has them).
    dv, pv = series.vehicle_m, series.vehicle_pair
    if np.isfinite(dv).any():
        kv = int(np.argmin(dv))
        min_v_sampled, min_v_time_sampled = float(dv[kv]), float(t[kv])
        min_pair = [int(ids[pv[kv, 0]]), int(ids[pv[kv, 1]])]
    else:
        min_v_sampled, min_v_time_sampled, min_pair = None, None, None
    da, pa = series.aux_m, series.aux_pair
    if np.isfinite(da).any():
        ka = int(np.argmin(da))
        min_a_sampled, min_a_time = float(da[ka]), float(t[ka])
        min_a_pair = [int(ids[pa[ka, 0]]), int(ids[pa[ka, 1]])]
    else:
        min_a_sampled, min_a_time, min_a_pair = None, None, None
    sep_sampled = int(np.count_nonzero(dv < r)) if r is not None else None
    aux_sampled = int(np.count_nonzero(da < r_alpha)) if r_alpha is not None else None

    min_v = record.min_vehicle_distance_m if record.min_vehicle_distance_m is not None else min_v_sampled
    if record.min_vehicle_distance_time_s is not None:
        min_v_time = record.min_vehicle_distance_time_s
    else:
        min_v_time = min_v_time_sampled
    min_a = record.min_aux_distance_m if record.min_aux_distance_m is not None else min_a_sampled
    sep = record.separation_violations if record.separation_violations is not None else sep_sampled
    auxv = record.aux_violations if record.aux_violations is not None else aux_sampled

    # Per vehicle.
    err = record.tracking_error_m()
    offs = record.aux_offset_m()
    vehicles = []
    for i in range(record.n_vehicles):
        e = err[:, i]
        r_b = float(record.r_b_m[i])
        finite = np.flatnonzero(np.isfinite(e))
        if finite.size:
            kp = finite[int(np.argmax(e[finite]))]
            peak, peak_t, final = float(e[kp]), float(t[kp]), float(e[finite[-1]])
        else:
            peak = peak_t = final = None
        max_off = _nanmax(offs[:, i])
        converged = bool(final is not None and final <= r_b)
        vehicles.append(
            {
                "id": int(ids[i]),
                "max_aux_offset_m": _sig(max_off),
                "r_b_m": _sig(r_b),
                "max_abs_turn_rate_rad_s": _sig(_nanmax(np.abs(record.turn_rate_rad_s[:, i]))),
                "turn_rate_limit_rad_s": _sig(record.turn_rate_limit_rad_s[i]),
                "peak_tracking_error_m": _sig(peak),
                "final_tracking_error_m": _sig(final),
                "converged": converged,
                "peak_tracking_error_time_s": _time(peak_t),
                "time_to_converge_s": _time(_time_to_converge(t, e, r_b)),
                "aux_offset_within_r_b": bool(math.isfinite(max_off) and max_off <= r_b + _LENGTH_TOL_M),
            }
        )

    conflicts = conflict_intervals(t, da, h_alpha) if h_alpha is not None else []
    conflicts = [{"start_s": _time(c["start_s"]), "end_s": _time(c["end_s"])} for c in conflicts]
    open_at_end = bool(h_alpha is not None and da[-1] < h_alpha)
    wall = float(record.wall_time_s)
    rtf = duration / wall if wall > 0 else None

    m: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "scenario": record.scenario,
        "mode": record.mode,
        "duration_s": _time(duration),
        "step_s": _sig(record.step_s),
        "params": _jsonable(record.params),
        "min_vehicle_distance_m": _sig(min_v),
        "min_vehicle_distance_time_s": _time(min_v_time),
        "min_aux_distance_m": _sig(min_a),
        "separation_violations": sep,
        "aux_violations": auxv,
        "vehicles": vehicles,
        "all_converged": bool(all(v["converged"] for v in vehicles)),
        "conflicts": conflicts,
        "wall_time_s": _sig(wall),
        "realtime_factor": _sig(rtf),
        # Extra keys.
        "n_vehicles": record.n_vehicles,
        "n_samples": record.n_samples,
        "start_time_s": _time(t[0]),
        "min_vehicle_distance_pair": min_pair,
        "min_aux_distance_time_s": _time(min_a_time),
        "min_aux_distance_pair": min_a_pair,
        "min_vehicle_distance_sampled_m": _sig(min_v_sampled),
        "min_aux_distance_sampled_m": _sig(min_a_sampled),
        "separation_violations_sampled": sep_sampled,
        "aux_violations_sampled": aux_sampled,
        "safety_figures_step_exact": any(
            getattr(record, k) is not None
            for k in (
                "separation_violations",
                "aux_violations",
                "min_vehicle_distance_m",
                "min_aux_distance_m",
            )
        ),
        "conflict_open_at_end": open_at_end,
        "all_aux_offsets_within_r_b": bool(all(v["aux_offset_within_r_b"] for v in vehicles)),
    }
    for key, value in record.extra.items():
        if key not in m:
            m[key] = _jsonable(value)
    return _jsonable(m)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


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
    record: RunRecord, out_dir: str | os.PathLike, *, plots: bool = True
) -> dict:
    """Write ``metrics.json``, ``timeseries.csv`` and (optionally) the three figures."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    series = safety_series(record)
    metrics = compute_metrics(record, series)
    with open(out / "metrics.json", "w") as fh:
        json.dump(metrics, fh, indent=2, allow_nan=False)
        fh.write("\n")
    write_timeseries(record, out / "timeseries.csv")
    if plots:
        from sim_bridge import plots as _plots

        _plots.plot_trajectories(record, out / "trajectories.png", series=series)
        _plots.plot_separation(record, out / "separation.png", series=series)
        _plots.plot_tracking_error(record, out / "tracking_error.png", series=series)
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


def with_extra(record: RunRecord, **extra: Any) -> RunRecord:
    """A copy of ``record`` with more ``extra`` keys."""
    return replace(record, extra={**record.extra, **extra})
