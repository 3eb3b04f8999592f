"""A run's figures: per-sample safety series and the ``metrics.json`` dictionary.

:func:`safety_series` gives the minimum pairwise vehicle and auxiliary distance at every sample
(:func:`pairwise_min_distance`), :func:`conflict_intervals` the spans with some auxiliary pair
inside ``h^α``, and :func:`compute_metrics` reduces a :class:`~sim_bridge.output.recording.RunRecord`
to the ``metrics.json`` dictionary of the run-output format (schema :data:`SCHEMA_VERSION`,
required keys :data:`METRICS_KEYS` and :data:`VEHICLE_KEYS` in their order, then extra keys).

Safety thresholds are read from ``record.params`` (``R_m``, ``r_m``, ``r_alpha_m``, ``h_alpha_m``).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from sim_bridge.output.recording import RunRecord
from swarm_agent.core.trajectories import DesiredTracks

__all__ = [
    "SafetySeries",
    "pairwise_min_distance",
    "safety_series",
    "conflict_intervals",
    "CONFLICT_CLEAR_S",
    "compute_metrics",
    "SCHEMA_VERSION",
    "METRICS_KEYS",
    "VEHICLE_KEYS",
]

SCHEMA_VERSION = 1
CONFLICT_CLEAR_S = 2.0  # a conflict closes once no auxiliary pair has been inside h^alpha for this long

#: Top-level keys the run-output format requires, in its order.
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

#: Per-vehicle keys the run-output format requires, in its order.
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

# Remark 4.1 starts the auxiliary exactly r_B away: allow round-off on that boundary.
_LENGTH_TOL_M = 1e-6

# Up to this many vehicles, pairwise distances are computed over all pairs at once.
_ALL_PAIRS_MAX_N = 64
# Number of pair distances evaluated per chunk (bounds memory for long runs).
_PAIR_CHUNK = 2_000_000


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


def conflict_intervals(t_s, aux_min_m, h_alpha_m: float, clear_s: float = CONFLICT_CLEAR_S) -> list[dict]:
    """Conflicts: intervals during which some auxiliary pair was inside ``h_alpha`` (``d <
    h_alpha``), each closed only once no pair has been inside for ``clear_s``.

    From samples: a conflict starts at the first sample in conflict and ends at the first sample
    of the stretch clear of it, if that stretch lasts ``clear_s``; shorter gaps are part of it, so
    that a pair hovering on ``h_alpha`` (in and out for a few steps at a time) reads as one
    conflict. One not closed so by the end of the record is open: it ends at the last sample.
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
    ends.append(t.shape[0] - 1)  # the record's end: a stretch clear to it must last clear_s too
    out: list[dict] = []
    for s, e in zip(starts, ends):
        if out and t[s] - out[-1]["end_s"] < clear_s:
            out[-1]["end_s"] = float(t[e])
        else:
            out.append({"start_s": float(t[s]), "end_s": float(t[e])})
    if t[-1] - out[-1]["end_s"] < clear_s:
        out[-1]["end_s"] = float(t[-1])
    return out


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


def _closest(d: np.ndarray, pairs: np.ndarray, t: np.ndarray, ids: np.ndarray) -> tuple:
    """``(distance, time, [id, id])`` of the closest sample of a series; ``None`` each without a pair."""
    if not np.isfinite(d).any():
        return None, None, None
    k = int(np.argmin(d))
    return float(d[k]), float(t[k]), [int(ids[pairs[k, 0]]), int(ids[pairs[k, 1]])]


def intruder_figures(record: RunRecord, intruders, safe_distance_m: float) -> list[dict]:
    """Per ``[[intruders]]`` entry (``IntruderSpec``): the closest any aircraft came to it over the
    samples, when and which, and the samples with one closer than ``safe_distance_m`` (r_I)."""
    tracks = DesiredTracks([i.trajectory for i in intruders])
    where, velocity = tracks.evaluate(record.t_s)  # (K, M, 2)
    out = []
    for m, intruder in enumerate(intruders):
        d = np.hypot(*(record.position_m - where[:, m:m + 1, :]).transpose(2, 0, 1))  # (K, N)
        d = np.where(np.isnan(d), np.inf, d)  # a vehicle not reported at a sample
        if not np.isfinite(d).any():
            continue
        k, i = np.unravel_index(int(np.argmin(d)), d.shape)
        out.append({"icao_address": int(intruder.icao_address),
                    "speed_m_s": _sig(float(np.hypot(*velocity[0, m]))),
                    "min_distance_m": _sig(float(d[k, i])), "min_distance_time_s": _time(float(record.t_s[k])),
                    "min_distance_vehicle": int(record.ids[i]), "safe_distance_m": _sig(safe_distance_m),
                    "losses_sampled": int(np.count_nonzero(d.min(axis=1) < safe_distance_m)),
                    "min_distance_by_vehicle_m": {str(int(v)): _sig(float(d[:, j].min()))
                                                  for j, v in enumerate(record.ids)}})
    return out


def compute_metrics(record: RunRecord, series: SafetySeries | None = None) -> dict:
    """The ``metrics.json`` dictionary of a run (schema 1: the required keys, then extra keys)."""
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
    dv, da = series.vehicle_m, series.aux_m
    min_v_sampled, min_v_time_sampled, min_pair = _closest(dv, series.vehicle_pair, t, ids)
    min_a_sampled, min_a_time, min_a_pair = _closest(da, series.aux_pair, t, ids)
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
    open_at_end = bool(conflicts and conflicts[-1]["end_s"] == float(t[-1]))  # not closed by the end
    conflicts = [{"start_s": _time(c["start_s"]), "end_s": _time(c["end_s"])} for c in conflicts]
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
