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
    _cumulative(ax, [o.conflict_end_s for o in outcomes if o.conflict_end_s is not None and o.open_conflict_s is None], n,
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


def report_blocks(summary: dict) -> list[tuple]:
    """The report as blocks, rendered to ``report.md`` and ``index.html`` alike: ("h1", text),
    ("p", text), ("table", header, rows), ("img", file, alt), ("ul", items). Texts may hold
    ``**bold**`` and ``code`` spans."""
    def pct(x: float) -> str:
        return f"{100 * x:.3g} %"

    s = summary
    live = s["liveness"]
    t = s["time_to_resolve_s"]
    b = s["back_on_track"]["time_s"]

    def row(label: str, key: str) -> tuple:
        return (label, s[key]["encounters"], pct(s[key]["rate"]), pct(s[key]["upper_95"]))

    blocks = [
        ("h1", f"Campaign {s['spec']['name']}"),
        ("p", f"{s['encounters']} encounters ({s['aircraft']} aircraft, {s['aircraft_hours']:.1f} aircraft-hours), seed "
              f"{s['seed']}, {s['duration_s']:g} s each at a {s['step_s']:g} s step; {s['wall_s']:.0f} s on "
              f"{s['workers']} worker(s)."),
        ("table", ("", "encounters", "rate", "95 % upper bound"), [
            row("separation lost (closer than r)", "separation_losses"),
            row("auxiliaries closer than r^α", "aux_violations"),
            row(f"deadlocked (a conflict open at the end for {s['deadlock_open_s']:.3g} s or more)", "deadlocks"),
            ("every aircraft back within r_B of its track", s["back_on_track"]["encounters"],
             pct(s["back_on_track"]["rate"]), ""),
        ]),
        ("p", f"**Liveness** is judged on the {live['encounters']} encounters whose desired tracks were pairwise at "
              f"least h^α apart over the last {pct(live['settle_fraction'])} of the duration (on the others the tracks "
              f"themselves conflict until late): {pct(live['resolved_share'])} resolved "
              f"({live['deadlocks']['encounters']} deadlocked, 95 % upper bound {pct(live['deadlocks']['upper_95'])}), "
              f"every aircraft back on its track in {pct(live['back_on_track']['rate'])}, "
              f"{_over_all_text(live['back_on_track']['all_s'])}."),
        ("p", f"Excursions beyond r_B: {s['excursions']['aircraft']} aircraft in {s['excursions']['encounters']} "
              f"encounters, the largest {s['excursions']['largest_ratio']:.4f} r_B. "
              f"Conflicts resolved at: {_spread_text(t)}. Back on track at: {_spread_text(b)}; over every encounter "
              f"{_over_all_text(s['back_on_track']['all_s'])}."),
        ("table", ("geometry", "encounters", "separation lost", "deadlocked", "back on track", "judged for liveness",
                   "deadlocked of those"),
         [(g, v["encounters"], v["separation_losses"], v["deadlocks"], v["back_on_track"], v["judged_for_liveness"],
           v["deadlocks_judged"]) for g, v in s["by_geometry"].items()]),
        ("img", "campaign.png", "campaign"),
    ]
    if "intruders" in s:
        blocks += _intruder_blocks(s["intruders"], pct)
    if s["replays"]:
        blocks += [("p", "Replays (`swarm-sim batch FILE --out DIR`, or `swarm-sim view FILE`):"),
                   ("ul", [f"`{r['file']}`: {r['why']}" for r in s["replays"]])]
    return blocks


def _intruder_blocks(intruders: dict, pct) -> list[tuple]:
    """The encounters with an intruder, within and beyond Theorem 13.1's speed bound."""
    def side(label: str, v: dict) -> tuple:
        closest = v["min_distance_m"].get("min")
        return (label, v["encounters"], f"{v['losses']['encounters']} ({pct(v['losses']['upper_95'])})",
                f"{v['swarm_separation_losses']['encounters']} ({pct(v['swarm_separation_losses']['upper_95'])})",
                v["barrier_violations"]["encounters"],
                "" if closest is None else f"{closest:.2f} m ({v['min_distance_m']['min_over_r_i']:.2f} r_I)")

    return [
        ("p", f"**Intruders** ({intruders['encounters']} encounters with one; r_I = {intruders['safe_distance_m']:g} m; "
              "docs/controller.md section 13):"),
        ("table", ("intruder speed", "encounters", "closer than r_I (95 % upper bound)",
                   "swarm separation lost (95 % upper bound)", "auxiliary inside a_I", "closest"),
         [side("within the bound (≤ min κ^α)", intruders["within_bound"]),
          side("beyond the bound", intruders["beyond_bound"])]),
    ]


def write_report(summary: dict, path: Path) -> None:
    """``report.md``: the report's blocks in Markdown."""
    lines: list[str] = []
    for block in report_blocks(summary):
        kind = block[0]
        if kind == "h1":
            lines += [f"# {block[1]}", ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "table":
            _, header, rows = block
            lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
            lines.append("")
        elif kind == "img":
            lines += [f"![{block[2]}]({block[1]})", ""]
        elif kind == "ul":
            lines += [f"- {item}" for item in block[1]]
    path.write_text("\n".join(lines).rstrip("\n") + "\n")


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
