"""A campaign's figures from its encounters' outcomes: ``campaign.json`` (schema in
docs/campaign.md) and ``encounters.csv``, one row per encounter."""

from __future__ import annotations

import csv
from dataclasses import fields
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.stats import beta

from sim_bridge.campaign.runner import Outcome

SCHEMA_VERSION = 1
CONFIDENCE = 0.95
WORST_KEPT = 5  # the encounters of smallest separation written for replay besides every failing one


def clopper_pearson_upper(events: int, trials: int, confidence: float = CONFIDENCE) -> float:
    """One-sided upper bound on a rate seen ``events`` times in ``trials`` (exact binomial):
    with 0 events, 1 - (1 - confidence)^(1/trials), about 3/trials at 95 %."""
    if trials <= 0:
        return 1.0
    if events >= trials:
        return 1.0
    return float(beta.ppf(confidence, events + 1, trials - events))


def _rate(events: int, trials: int) -> dict:
    return {"encounters": events, "rate": events / trials if trials else 0.0,
            "upper_95": clopper_pearson_upper(events, trials)}


def _spread(values: Sequence[float]) -> dict | None:
    if not values:
        return None
    v = np.asarray(values, dtype=float)
    return {"n": int(v.size), "p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99)), "max": float(v.max())}


def _over_all(values: Sequence[float | None]) -> dict | None:
    """p50 and p95 over every encounter, one never reached counting as later than any: null
    where that share of the encounters did not get there by the end."""
    if not values:
        return None
    v = np.array([np.inf if x is None else x for x in values], dtype=float)
    return {key: None if not np.isfinite(q := float(np.quantile(v, p, method="inverted_cdf"))) else q
            for key, p in (("p50", 0.5), ("p95", 0.95))}


def judged_for_liveness(outcome: Outcome, duration_s: float, settle_fraction: float) -> bool:
    """Were the encounter's desired tracks pairwise at least h^alpha apart over the last
    ``settle_fraction`` of its duration? Only then can every conflict have resolved and every
    aircraft be back on its track; otherwise the tracks themselves conflicted until late,
    whatever the controller did (docs/controller.md section 11)."""
    return outcome.tracks_close_s is None or outcome.tracks_close_s <= (1.0 - settle_fraction) * duration_s


def _liveness(outcomes: Sequence[Outcome]) -> dict:
    n = len(outcomes)
    deadlocks = sum(o.deadlock for o in outcomes)
    return {"encounters": n, "deadlocks": _rate(deadlocks, n), "resolved_share": 1.0 - deadlocks / n if n else 1.0,
            "back_on_track": {**_rate(sum(o.back_on_track_s is not None for o in outcomes), n),
                              "all_s": _over_all([o.back_on_track_s for o in outcomes])}}


def _intruder_side(outcomes: Sequence[Outcome], intruder_safe_distance_m: float) -> dict:
    n = len(outcomes)
    closest = [o.min_intruder_m for o in outcomes if o.min_intruder_m is not None]
    return {
        "encounters": n,
        "losses": {**_rate(sum(1 for o in outcomes if o.intruder_loss_steps), n),
                   "steps": sum(o.intruder_loss_steps for o in outcomes)},
        "barrier_violations": _rate(sum(1 for o in outcomes if o.intruder_barrier_steps), n),
        "swarm_separation_losses": _rate(sum(1 for o in outcomes if o.separation_loss_steps), n),
        "swarm_aux_violations": _rate(sum(1 for o in outcomes if o.aux_violation_steps), n),
        "min_distance_m": {**(_spread(closest) or {}), "min": min(closest, default=None),
                           "min_over_r_i": min(closest) / intruder_safe_distance_m if closest else None},
    }


def _intruders(outcomes: Sequence[Outcome], intruder_safe_distance_m: float) -> dict | None:
    """The encounters with an intruder, split by its speed against Theorem 13.1's bound."""
    crossed = [o for o in outcomes if o.intruder_speed_ratio is not None]
    if not crossed:
        return None
    below = [o for o in crossed if o.intruder_speed_ratio <= 1.0]
    above = [o for o in crossed if o.intruder_speed_ratio > 1.0]
    return {"encounters": len(crossed), "safe_distance_m": intruder_safe_distance_m,
            "within_bound": _intruder_side(below, intruder_safe_distance_m),
            "beyond_bound": _intruder_side(above, intruder_safe_distance_m)}


def summarise(outcomes: Sequence[Outcome], duration_s: float, safe_distance_m: float, settle_fraction: float,
              intruder_safe_distance_m: float | None = None) -> dict:
    """Every figure of campaign.json but the run's own (spec, seed, wall time, replays);
    ``intruder_safe_distance_m``: r_I, where the encounters have intruders."""
    n = len(outcomes)
    judged = [o for o in outcomes if judged_for_liveness(o, duration_s, settle_fraction)]
    judged_index = {o.index for o in judged}
    every = _liveness(outcomes)
    aircraft = sum(o.aircraft for o in outcomes)
    losses = [o for o in outcomes if o.separation_loss_steps]
    resolved = [o.conflict_end_s for o in outcomes if o.conflict_end_s is not None and o.open_conflict_s is None]
    separations = [o.min_separation_m for o in outcomes if o.min_separation_m is not None]
    by_geometry = {}
    for g in sorted({o.geometry for o in outcomes}):
        mine = [o for o in outcomes if o.geometry == g]
        by_geometry[g] = {
            "encounters": len(mine),
            "separation_losses": sum(1 for o in mine if o.separation_loss_steps),
            "deadlocks": sum(o.deadlock for o in mine),
            "back_on_track": sum(o.back_on_track_s is not None for o in mine),
            "judged_for_liveness": sum(o.index in judged_index for o in mine),
            "deadlocks_judged": sum(o.deadlock for o in mine if o.index in judged_index),
        }
    return {
        "encounters": n,
        "aircraft": aircraft,
        "aircraft_hours": aircraft * duration_s / 3600.0,
        "separation_losses": {**_rate(len(losses), n), "steps": sum(o.separation_loss_steps for o in losses)},
        "aux_violations": _rate(sum(1 for o in outcomes if o.aux_violation_steps), n),
        "excursions": {"encounters": sum(1 for o in outcomes if o.excursions), "aircraft": sum(o.excursions for o in outcomes),
                       "largest_ratio": max((o.max_aux_offset_ratio for o in outcomes), default=0.0)},
        "conflicts": {"encounters": sum(1 for o in outcomes if o.conflicts), "most": max((o.conflicts for o in outcomes), default=0),
                      "open_at_end": sum(o.open_conflict_s is not None for o in outcomes)},
        "deadlocks": every["deadlocks"],
        "resolved_share": every["resolved_share"],
        "back_on_track": {**every["back_on_track"],
                          "time_s": _spread([o.back_on_track_s for o in outcomes if o.back_on_track_s is not None])},
        "liveness": {"settle_fraction": settle_fraction, **_liveness(judged)},
        "silent": {"encounters": sum(1 for o in outcomes if o.silent_aircraft),
                   "separation_losses": sum(1 for o in losses if o.silent_aircraft)},
        "time_to_resolve_s": _spread(resolved),
        "peak_tracking_error_m": _spread([o.peak_tracking_error_m for o in outcomes]),
        "min_separation_m": {"min": min(separations, default=None),
                             "over_r": {"min": min(separations) / safe_distance_m if separations else None}},
        "by_geometry": by_geometry,
        **({"intruders": figures} if (figures := _intruders(outcomes, intruder_safe_distance_m or safe_distance_m)) else {}),
    }


def to_replay(outcomes: Sequence[Outcome]) -> list[tuple[Outcome, str]]:
    """Every failing encounter, then the WORST_KEPT of smallest separation, with why."""
    chosen = [(o, "failed") for o in outcomes if o.failed]
    taken = {o.index for o, _ in chosen}
    close = sorted((o for o in outcomes if o.min_separation_m is not None and o.index not in taken),
                   key=lambda o: o.min_separation_m)
    return chosen + [(o, "smallest separation") for o in close[:WORST_KEPT]]


def write_table(outcomes: Sequence[Outcome], path: Path) -> None:
    names = [f.name for f in fields(Outcome)]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for o in outcomes:
            w.writerow(["" if (v := getattr(o, name)) is None else (f"{v:.6g}" if isinstance(v, float) else v)
                        for name in names])
