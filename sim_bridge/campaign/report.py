"""A campaign's figure and its one-page report.

``campaign.png``: the closest approach of each encounter over r (log scale, by geometry), when
the conflicts ended and when every aircraft was back on track (cumulative shares), and the
peak tracking error over the largest r_B. Rendering uses the Agg backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim_bridge.campaign.runner import Outcome  # noqa: E402
from sim_bridge.campaign.spec import CampaignSpec  # noqa: E402


def _cumulative(ax, values: Sequence[float], total: int, label: str) -> None:
    v = np.sort(np.asarray(values, dtype=float))
    ax.step(np.concatenate(([0.0], v)), np.arange(v.size + 1) / total, where="post",
            label=label if v.size else f"{label}: none")


def plot_campaign(outcomes: Sequence[Outcome], spec: CampaignSpec, path: Path) -> None:
    r = spec.geometry.safe_distance_m
    n = len(outcomes)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axes[0]
    geometries = sorted({o.geometry for o in outcomes})
    ratios = [[o.min_separation_m / r for o in outcomes if o.geometry == g and o.min_separation_m is not None]
              for g in geometries]
    finite = [x for group in ratios for x in group]
    if finite:
        bins = np.geomspace(min(min(finite), 0.5), max(finite) * 1.05, 40)
        ax.hist(ratios, bins=bins, stacked=True, label=geometries)
        ax.set_xscale("log")
    ax.axvline(1.0, color="k", lw=1.2, ls="--", label="r")
    ax.axvline(spec.geometry.r_alpha_m / r, color="grey", lw=1, ls=":", label="r^α")
    ax.set(xlabel="closest approach / r", ylabel="encounters", title=f"{n} encounters: closest approach")
    ax.legend(fontsize=7)

    ax = axes[1]
    _cumulative(ax, [o.conflict_end_s for o in outcomes if o.conflict_end_s is not None and not o.deadlock], n,
                "conflicts resolved")
    _cumulative(ax, [o.back_on_track_s for o in outcomes if o.back_on_track_s is not None], n,
                "every aircraft within r_B of z^d")
    ax.set(xlim=(0, spec.campaign.duration_s), ylim=(0, 1.02), xlabel="time (s)", ylabel="share of encounters",
           title="liveness")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)

    ax = axes[2]
    peak = np.array([o.peak_tracking_error_m for o in outcomes]) / spec.max_r_b_m
    ax.hist(peak, bins=40)
    ax.set(xlabel="peak tracking error / max r_B", ylabel="encounters", title="tracking")
    fig.suptitle(f"campaign {spec.campaign.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(summary: dict, path: Path) -> None:
    def pct(x: float) -> str:
        return f"{100 * x:.3g} %"

    s = summary
    live = s["liveness"]
    t = s["time_to_resolve_s"]
    b = s["back_on_track"]["time_s"]
    lines = [
        f"# Campaign {s['spec']['name']}", "",
        f"{s['encounters']} encounters ({s['aircraft']} aircraft, {s['aircraft_hours']:.1f} aircraft-hours), seed "
        f"{s['seed']}, {s['duration_s']:g} s each at a {s['step_s']:g} s step; {s['wall_s']:.0f} s on {s['workers']} "
        "worker(s).", "",
        "| | encounters | rate | 95 % upper bound |", "|---|---|---|---|",
        f"| separation lost (closer than r) | {s['separation_losses']['encounters']} | {pct(s['separation_losses']['rate'])} "
        f"| {pct(s['separation_losses']['upper_95'])} |",
        f"| auxiliaries closer than r^α | {s['aux_violations']['encounters']} | {pct(s['aux_violations']['rate'])} "
        f"| {pct(s['aux_violations']['upper_95'])} |",
        f"| deadlocked (still avoiding at the end) | {s['deadlocks']['encounters']} | {pct(s['deadlocks']['rate'])} "
        f"| {pct(s['deadlocks']['upper_95'])} |",
        f"| every aircraft back within r_B of its track | {s['back_on_track']['encounters']} | "
        f"{pct(s['back_on_track']['rate'])} | |", "",
        f"**Liveness** is judged on the {live['encounters']} encounters whose desired tracks were pairwise at least h^α "
        f"apart over the last {pct(live['settle_fraction'])} of the duration (on the others the tracks themselves "
        f"conflict until late): {pct(live['resolved_share'])} resolved ({live['deadlocks']['encounters']} deadlocked, "
        f"95 % upper bound {pct(live['deadlocks']['upper_95'])}), every aircraft back on its track in "
        f"{pct(live['back_on_track']['rate'])}, {_over_all_text(live['back_on_track']['all_s'])}.", "",
        f"Excursions beyond r_B: {s['excursions']['aircraft']} aircraft in {s['excursions']['encounters']} encounters, "
        f"the largest {s['excursions']['largest_ratio']:.4f} r_B.",
        f"Conflicts resolved at: {_spread_text(t)}. Back on track at: {_spread_text(b)}; over every encounter "
        f"{_over_all_text(s['back_on_track']['all_s'])}.", "",
        "| geometry | encounters | separation lost | deadlocked | back on track | judged for liveness | deadlocked of those |",
        "|---|---|---|---|---|---|---|",
        *(f"| {g} | {v['encounters']} | {v['separation_losses']} | {v['deadlocks']} | {v['back_on_track']} | "
          f"{v['judged_for_liveness']} | {v['deadlocks_judged']} |" for g, v in s["by_geometry"].items()), "",
        "![campaign](campaign.png)", "",
    ]
    if s["replays"]:
        lines += ["Replays (`swarm-sim batch FILE --out DIR`):", ""]
        lines += [f"- `{r['file']}`: {r['why']}" for r in s["replays"]]
    path.write_text("\n".join(lines) + "\n")


def _spread_text(spread: dict | None) -> str:
    if spread is None:
        return "none"
    return f"median {spread['p50']:.0f} s, 95th percentile {spread['p95']:.0f} s, last {spread['max']:.0f} s (n = {spread['n']})"


def _over_all_text(over_all: dict | None) -> str:
    def at(x: float | None) -> str:
        return "not by the end" if x is None else f"{x:.0f} s"

    if over_all is None:
        return "none"
    return f"median {at(over_all['p50'])}, 95th percentile {at(over_all['p95'])}"
