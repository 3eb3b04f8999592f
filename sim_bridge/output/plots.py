"""The three figures every run writes (after Figs. 5-7 of the paper).

- :func:`plot_trajectories`: desired tracks (solid), auxiliary paths (fine dotted), vehicle
  positions (small markers every 5 s / 10 s) in two time panels, with circles of radius
  ``r^α/2`` around the auxiliaries at the end of each panel (Fig. 5).
- :func:`plot_separation`: minimum pairwise vehicle and auxiliary distance against time, with
  ``r``, ``r^α``, ``h^α`` and ``R`` marked and conflict intervals shaded (Fig. 6).
- :func:`plot_tracking_error`: ``‖z^d_i − z_i‖`` per vehicle with each ``r_Bi`` dashed (Fig. 7).

Each vehicle keeps one colour in all figures. With more than ``max_vehicles`` vehicles an evenly
spaced subset is drawn (the title says so); the separation figure shows minima only, so it is
complete at any size. Rendering uses the Agg backend and never opens a window.
"""

from __future__ import annotations

import os
from typing import Sequence

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch  # noqa: E402

from sim_bridge.output.metrics import SafetySeries, conflict_intervals, safety_series  # noqa: E402
from sim_bridge.output.recording import RunRecord  # noqa: E402

__all__ = [
    "vehicle_colors",
    "select_vehicles",
    "default_split_time",
    "plot_trajectories",
    "plot_separation",
    "plot_tracking_error",
    "MAX_VEHICLES_DRAWN",
]

#: Vehicles drawn individually before the figures switch to an evenly spaced subset.
MAX_VEHICLES_DRAWN = 20

_DPI = 150
_STYLE = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.color": "0.88",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": _DPI,
}
_CONFLICT_COLOR = "#f2c14e"


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def vehicle_colors(n: int) -> np.ndarray:
    """One RGBA colour per vehicle index, ``(n, 4)``; the same for every figure of a run."""
    if n <= 10:
        cmap = plt.get_cmap("tab10")
        return np.array([cmap(i) for i in range(n)]).reshape(n, 4)
    if n <= 20:
        cmap = plt.get_cmap("tab20")
        # Dark shades first, then light ones, so neighbouring ids stay distinct.
        order = list(range(0, 20, 2)) + list(range(1, 20, 2))
        return np.array([cmap(order[i]) for i in range(n)])
    cmap = plt.get_cmap("turbo")
    return cmap(np.linspace(0.05, 0.95, n))


def select_vehicles(n: int, max_vehicles: int = MAX_VEHICLES_DRAWN) -> np.ndarray:
    """Indices of the vehicles drawn individually: all, or an evenly spaced subset."""
    if n <= max_vehicles:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_vehicles)).astype(int))


def default_split_time(record: RunRecord, series: SafetySeries | None = None) -> float:
    """End of the first conflict interval, else the middle of the run."""
    t = record.t_s
    h_alpha = record.param("h_alpha_m")
    if h_alpha is not None and record.n_vehicles > 1:
        if series is None:
            series = safety_series(record)
        conflicts = conflict_intervals(t, series.aux_m, h_alpha)
        if conflicts and conflicts[0]["end_s"] < t[-1]:
            return float(conflicts[0]["end_s"])
    return float(0.5 * (t[0] + t[-1]))


def _title(record: RunRecord, what: str, shown: int | None = None) -> str:
    title = f"{record.scenario} ({record.mode}): {what}"
    if shown is not None and shown < record.n_vehicles:
        title += f"\n{shown} of {record.n_vehicles} vehicles shown"
    return title


def _conflicts(record: RunRecord, series: SafetySeries) -> list[dict]:
    h_alpha = record.param("h_alpha_m")
    if h_alpha is None:
        return []
    return conflict_intervals(record.t_s, series.aux_m, h_alpha)


def _shade_conflicts(ax, conflicts: Sequence[dict]) -> None:
    for c in conflicts:
        ax.axvspan(c["start_s"], c["end_s"], color=_CONFLICT_COLOR, alpha=0.18, lw=0, zorder=0)


def _save(fig: Figure, path: str | os.PathLike) -> None:
    fig.savefig(path, dpi=_DPI, bbox_inches="tight", facecolor="white")
    plt.close(fig)


def _marker_indices(t: np.ndarray, t0: float, t1: float, spacing: float) -> np.ndarray:
    """Sample indices nearest to ``t0, t0 + spacing, …, ≤ t1``."""
    if t1 <= t0:
        return np.flatnonzero(np.isclose(t, t0))[:1]
    # Keep the number of markers per vehicle reasonable on long panels.
    spacing = max(spacing, (t1 - t0) / 120.0)
    grid = np.arange(t0, t1 + 1e-9, spacing)
    idx = np.clip(np.searchsorted(t, grid - 1e-9), 0, t.shape[0] - 1)
    return np.unique(idx[(t[idx] >= t0 - 1e-9) & (t[idx] <= t1 + 1e-9)])


def _finite_xy(a: np.ndarray) -> np.ndarray:
    a = a.reshape(-1, 2)
    return a[np.all(np.isfinite(a), axis=1)]


# --------------------------------------------------------------------------------------------
# Fig. 5: trajectories
# --------------------------------------------------------------------------------------------


def plot_trajectories(
    record: RunRecord,
    path: str | os.PathLike,
    *,
    split_s: float | None = None,
    end_s: float | None = None,
    marker_spacing_s: tuple[float, float] = (5.0, 10.0),
    max_vehicles: int = MAX_VEHICLES_DRAWN,
    series: SafetySeries | None = None,
) -> None:
    """Two panels, ``[t0, split_s]`` and ``[split_s, end_s]`` (the paper: [0, 90] and [90, 300] s).

    ``split_s`` defaults to the end of the first conflict interval, else the middle of the run;
    ``end_s`` to the last sample.
    """
    t = record.t_s
    if t.shape[0] == 0:
        raise ValueError("record has no samples")
    t0 = float(t[0])
    t_end = float(t[-1]) if end_s is None else float(min(end_s, t[-1]))
    if split_s is None:
        split_s = default_split_time(record, series)
    split_s = float(np.clip(split_s, t0, t_end))
    shown = select_vehicles(record.n_vehicles, max_vehicles)
    colors = vehicle_colors(record.n_vehicles)
    r_alpha = record.param("r_alpha_m")

    windows = [(t0, split_s, marker_spacing_s[0]), (split_s, t_end, marker_spacing_s[1])]
    def limits(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each panel is scaled to what it draws (the paper: +-2R, then +-6R)."""
        pts = np.concatenate(
            [
                _finite_xy(record.desired_position_m[sel][:, shown]),
                _finite_xy(record.position_m[sel][:, shown]),
                _finite_xy(record.aux_position_m[sel][:, shown]),
            ]
        )
        if pts.shape[0]:
            lo, hi = pts.min(axis=0), pts.max(axis=0)
        else:
            lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
        pad = 0.05 * max(float(np.max(hi - lo)), 1.0) + (0.5 * r_alpha if r_alpha else 0.0)
        centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + pad  # square: equal aspect
        return centre - half, centre + half

    with plt.rc_context(_STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(11.0, 5.6), layout="constrained")
        big = len(shown) > 10
        for p, (ax, (ta, tb, spacing)) in enumerate(zip(axes, windows)):
            sel = (t >= ta - 1e-9) & (t <= tb + 1e-9)
            ks = np.flatnonzero(sel)
            mk = _marker_indices(t, ta, tb, spacing)
            k_end = ks[-1] if ks.size else 0
            for i in shown:
                c = colors[i]
                des = record.desired_position_m[ks, i]
                aux = record.aux_position_m[ks, i]
                pos = record.position_m[mk, i]
                ax.plot(des[:, 0], des[:, 1], "-", color=c, lw=1.1, alpha=0.75, zorder=2)
                ax.plot(aux[:, 0], aux[:, 1], ":", color=c, lw=0.9, zorder=3)
                ax.plot(
                    pos[:, 0], pos[:, 1], "o", ls="none", color=c,
                    ms=2.0 if big else 2.6, mew=0, zorder=4,
                )
                zf = record.position_m[k_end, i]
                ax.plot(zf[0], zf[1], "o", color=c, ms=5.0 if not big else 3.5,
                        mec="k", mew=0.6, zorder=6)
            if r_alpha:
                centres = record.aux_position_m[k_end, shown]
                ok = np.all(np.isfinite(centres), axis=1)
                circles = [Circle(tuple(xy), 0.5 * r_alpha) for xy in centres[ok]]
                ax.add_collection(
                    PatchCollection(
                        circles, facecolor="none", edgecolor=colors[shown][ok],
                        linewidth=0.9, zorder=5,
                    )
                )
            lo, hi = limits(sel)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("East x [m]")
            ax.set_ylabel("North y [m]")
            ax.set_title(f"({'ab'[p]})  t ∈ [{ta:g} s, {tb:g} s]", loc="left")

        fig.suptitle(_title(record, "trajectories", len(shown)), fontsize=11)
        veh_handles = [
            Line2D([], [], color=colors[i], marker="o", ms=5, lw=1.4, label=str(record.ids[i]))
            for i in shown
        ]
        style_handles = [
            Line2D([], [], color="0.3", lw=1.1, label="desired $z^d_i$"),
            Line2D([], [], color="0.3", ls=":", lw=1.0, label=r"auxiliary $z^\alpha_i$"),
            Line2D([], [], color="0.3", marker="o", ms=3, ls="none",
                   label=f"vehicle $z_i$ every {marker_spacing_s[0]:g} s / "
                         f"{marker_spacing_s[1]:g} s"),
            Line2D([], [], color="0.3", marker="o", ms=5, mec="k", ls="none",
                   label="$z_i$ at end of panel"),
        ]
        if r_alpha:
            style_handles.append(
                Line2D([], [], color="0.3", marker="o", ms=9, mfc="none", ls="none",
                       label=r"$r^\alpha/2$ around $z^\alpha_i$")
            )
        fig.legend(
            handles=veh_handles, title="vehicle", loc="outside right center",
            ncol=1 if len(veh_handles) <= 10 else 2, frameon=False, handlelength=1.6,
        )
        fig.legend(
            handles=style_handles, loc="outside lower center", ncol=len(style_handles),
            frameon=False, columnspacing=1.6,
        )
        _save(fig, path)


# --------------------------------------------------------------------------------------------
# Fig. 6: separation
# --------------------------------------------------------------------------------------------


def plot_separation(
    record: RunRecord,
    path: str | os.PathLike,
    *,
    series: SafetySeries | None = None,
) -> None:
    """Minimum pairwise vehicle and auxiliary distance against time."""
    if series is None:
        series = safety_series(record)
    t = record.t_s
    dv = np.where(np.isfinite(series.vehicle_m), series.vehicle_m, np.nan)
    da = np.where(np.isfinite(series.aux_m), series.aux_m, np.nan)
    R = record.param("R_m")
    lines = [
        (R, "$R$", "0.35", "-."),
        (record.param("h_alpha_m"), r"$h^\alpha$", "#c98a00", ":"),
        (record.param("r_alpha_m"), r"$r^\alpha$", "tab:blue", "--"),
        (record.param("r_m"), "$r$", "tab:red", "--"),
    ]
    lines = [ln for ln in lines if ln[0] is not None]

    with plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=(8.0, 4.4), layout="constrained")
        conflicts = _conflicts(record, series)
        _shade_conflicts(ax, conflicts)

        def label(d: np.ndarray, text: str) -> str:
            if not np.isfinite(d).any():
                return text
            k = int(np.nanargmin(d))
            return f"{text}: min {d[k]:.2f} m at {t[k]:.1f} s"

        ax.plot(t, dv, color="k", lw=1.3, zorder=3,
                label=label(dv, r"vehicles $\min_{i\ne j}\|z_i-z_j\|$"))
        ax.plot(t, da, color="tab:blue", lw=1.3, zorder=4,
                label=label(da, r"auxiliaries $\min_{i\ne j}\|z^\alpha_i-z^\alpha_j\|$"))
        for d, color in ((dv, "k"), (da, "tab:blue")):
            if np.isfinite(d).any():
                k = int(np.nanargmin(d))
                ax.plot(t[k], d[k], "o", color=color, ms=4.5, mec="white", mew=0.8, zorder=6)

        finite = np.concatenate([dv[np.isfinite(dv)], da[np.isfinite(da)]])
        top = float(finite.max()) * 1.05 if finite.size else 1.0
        ref = max([v for v, *_ in lines], default=0.0)
        if R is not None:
            top = min(top, 4.0 * R)
        top = max(top, 1.25 * ref, 1.0)
        for value, name, color, ls in lines:
            ax.axhline(value, color=color, ls=ls, lw=1.0, zorder=1)
            ax.text(
                1.005, value, f"{name} = {value:g} m", transform=ax.get_yaxis_transform(),
                color=color, va="center", ha="left", fontsize=8, clip_on=False,
            )
        handles, _ = ax.get_legend_handles_labels()
        if conflicts:
            handles.append(Patch(color=_CONFLICT_COLOR, alpha=0.35,
                                 label=r"conflict (some auxiliary pair inside $h^\alpha$)"))
        fig.legend(handles=handles, loc="outside lower center", ncol=2,
                   frameon=False, columnspacing=1.5)
        ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
        ax.set_ylim(0.0, top)
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("minimum pairwise distance [m]")
        ax.set_title(_title(record, "minimum pairwise distance"))
        _save(fig, path)


# --------------------------------------------------------------------------------------------
# Fig. 7: tracking error
# --------------------------------------------------------------------------------------------


def _worst_of_all(err: np.ndarray) -> np.ndarray:
    """Each sample's largest finite value over the aircraft (a row of ``err``); NaN where none has
    one yet (a run's first samples, before every SITL's truth has come)."""
    finite = np.isfinite(err)
    return np.where(finite.any(axis=1), np.max(np.where(finite, err, -np.inf), axis=1), np.nan)


def plot_tracking_error(
    record: RunRecord,
    path: str | os.PathLike,
    *,
    max_vehicles: int = MAX_VEHICLES_DRAWN,
    series: SafetySeries | None = None,
) -> None:
    """``‖z^d_i − z_i‖`` per vehicle against time, each ``r_Bi`` dashed in the vehicle's colour."""
    t = record.t_s
    err = record.tracking_error_m()
    shown = select_vehicles(record.n_vehicles, max_vehicles)
    colors = vehicle_colors(record.n_vehicles)
    t_lo, t_hi = float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0

    with plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=(8.0, 4.4), layout="constrained")
        if record.n_vehicles > 1 and record.param("h_alpha_m") is not None:
            if series is None:
                series = safety_series(record)
            conflicts = _conflicts(record, series)
            _shade_conflicts(ax, conflicts)
        else:
            conflicts = []
        segs = [np.column_stack([t, err[:, i]]) for i in shown]
        ax.add_collection(LineCollection(segs, colors=colors[shown], linewidths=1.2, zorder=3))
        # r_B: one dashed line per distinct radius, in the vehicle's colour, or in a neutral
        # colour when several vehicles share it; the legend says whose it is.
        r_b = record.r_b_m[shown]
        rb_handles = []
        dashes = ["--", "-.", (0, (6, 2, 1, 2, 1, 2)), (0, (1, 1.5))]
        for n_rb, value in enumerate(np.unique(r_b[np.isfinite(r_b)])):
            owners = shown[r_b == value]
            color = colors[owners[0]] if owners.size == 1 else "0.25"
            ls = "--" if owners.size == 1 else dashes[n_rb % len(dashes)]
            ax.axhline(value, color=color, ls=ls, lw=0.9, zorder=2)
            n_all = int(np.count_nonzero(record.r_b_m == value))
            if n_all <= 4:
                ids = ", ".join(str(record.ids[i]) for i in np.flatnonzero(record.r_b_m == value))
            else:
                ids = f"{n_all} vehicles"
            rb_handles.append(
                Line2D([], [], color=color, ls=ls, lw=0.9,
                       label=f"$r_B$ = {value:g} m ({ids})")
            )
        handles = [
            Line2D([], [], color=colors[i], lw=1.4, label=str(record.ids[i])) for i in shown
        ]
        if len(shown) < record.n_vehicles:
            worst = _worst_of_all(err)
            ax.plot(t, worst, color="k", lw=1.4, zorder=4)
            handles.append(Line2D([], [], color="k", lw=1.4, label=f"max of all {record.n_vehicles}"))
        rb_handles = rb_handles[:8]
        if conflicts:
            rb_handles.append(Patch(color=_CONFLICT_COLOR, alpha=0.35, label="conflict"))
        if rb_handles:
            handles.append(Line2D([], [], ls="none", label=" "))
            handles.extend(rb_handles)
        fig.legend(
            handles=handles, title="vehicle", loc="outside right upper",
            frameon=False, ncol=1 if len(handles) <= 14 else 2,
        )
        ymax = np.nanmax(np.concatenate([err[:, shown].ravel(), r_b, [1.0]]))
        ax.set_xlim(t_lo, t_hi)
        ax.set_ylim(0.0, 1.08 * float(ymax) if np.isfinite(ymax) else 1.0)
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(r"tracking error $\|z^d_i - z_i\|$ [m]")
        ax.set_title(_title(record, "tracking error", len(shown)))
        _save(fig, path)
