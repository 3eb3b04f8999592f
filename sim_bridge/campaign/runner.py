"""Fly a campaign's encounters, a chunk at a time in one set of arrays (``sim_bridge.batch.engine``),
and say of each what a user must know: was separation kept, did its conflicts resolve, when was
every aircraft back on its track.

Chunks are fixed ranges of encounter indices (``[campaign] chunk_encounters``), each flown
whole by one worker, so the results are the same for any number of workers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sim_bridge.batch.engine import Swarms
from sim_bridge.campaign.generator import Encounter, draw_encounter
from sim_bridge.campaign.spec import CampaignSpec

_EDGE = 1e-9  # round-off allowed on the bounds that Remark 4.1 and Theorem 4.1 sit on


@dataclass(frozen=True)
class Outcome:
    """One encounter's figures (campaign.json ``encounters[]``, docs/campaign.md)."""

    index: int
    geometry: str
    aircraft: int
    min_separation_m: float | None  # None: no two aircraft ever within radio range
    separation_loss_steps: int  # steps with two aircraft closer than r
    min_aux_distance_m: float | None
    aux_violation_steps: int  # steps with two auxiliaries closer than r^alpha
    max_aux_offset_ratio: float  # the largest |z - z^alpha| / r_B of its aircraft (r_B' with margins)
    excursions: int  # aircraft that left r_B of their auxiliary
    peak_tracking_error_m: float  # the largest |z - z^d|
    conflict_end_s: float | None  # the last time any of its aircraft avoided; None: none ever did
    deadlock: bool  # a conflict open at the end, for at least [campaign] deadlock_open_s
    back_on_track_s: float | None  # from then on every aircraft within r_B of z^d; None: not by the end
    tracks_close_s: float | None  # the last time two desired points were within h^alpha; None: never
    conflicts: int = 0  # stretches of avoiding, each closed by CONFLICT_CLEAR_S clear of it
    open_conflict_s: float | None = None  # how long the conflict open at the end had been; None: none was
    silent_aircraft: int = 0  # aircraft whose agent fell silent (``[silence]``)
    intruder_speed_ratio: float | None = None  # the intruder's speed over Theorem 13.1's bound; None: no intruder
    min_intruder_m: float | None = None  # the closest an aircraft came to it
    intruder_loss_steps: int = 0  # steps with an aircraft closer than r_I to it
    intruder_barrier_steps: int = 0  # steps with an auxiliary inside a_I of it while in a barrier

    @property
    def failed(self) -> bool:
        return (self.separation_loss_steps > 0 or self.aux_violation_steps > 0 or self.excursions > 0
                or self.intruder_loss_steps > 0 or self.intruder_barrier_steps > 0)


def fly_chunk(spec: CampaignSpec, seed: int, indices: range) -> list[Outcome]:
    """Draw and fly encounters ``indices`` together; their outcomes in index order."""
    encounters = [draw_encounter(spec, seed, i) for i in indices]
    return fly_encounters(spec, encounters)


def fly_encounters(spec: CampaignSpec, encounters: list[Encounter], compiled: bool = True) -> list[Outcome]:
    """Fly ``encounters`` together, on the compiled kernel unless ``compiled`` is off (the NumPy
    engine, the reference); their outcomes in their order."""
    radios = [replace(spec.radio, seed=e.raw["radio"]["seed"]) for e in encounters]
    swarm = Swarms([e.scenario for e in encounters], radios, spec.step_s, spec.batch, spec.margins, compiled)
    steps = int(round(spec.campaign.duration_s / spec.step_s))
    swarm.fly(steps)
    swarm.control()  # the last step's tally
    return outcomes(swarm, encounters, steps * spec.step_s, spec.deadlock_open_s)


def outcomes(swarm: Swarms, encounters: list[Encounter], end_s: float, deadlock_open_s: float) -> list[Outcome]:
    """Each encounter's figures from ``swarm``'s tally, flown to ``end_s``: a conflict still open
    there is a deadlock once it has been open for ``deadlock_open_s``."""
    tally = swarm.tally
    ratio = tally.max_aux_offset_m / swarm.r_b_bound_m
    max_ratio = tally.per_swarm_max(ratio)
    excursions = np.add.reduceat((ratio > 1.0 + _EDGE).astype(np.int64), tally.first_row)
    peak_error = tally.per_swarm_max(tally.peak_tracking_error_m)
    off_track = tally.per_swarm_max(tally.last_off_track_s)
    last_step = end_s - 0.5 * swarm.dt_s
    open_s = tally.open_conflict_s(end_s)
    out = []
    for g, e in enumerate(encounters):
        out.append(Outcome(
            index=e.index, geometry=e.geometry, aircraft=len(e.scenario.vehicles),
            min_separation_m=_finite(tally.min_vehicle_m[g]),
            separation_loss_steps=int(tally.separation_violations[g]),
            min_aux_distance_m=_finite(tally.min_aux_m[g]),
            aux_violation_steps=int(tally.aux_violations[g]),
            max_aux_offset_ratio=float(max_ratio[g]), excursions=int(excursions[g]),
            peak_tracking_error_m=float(peak_error[g]),
            conflict_end_s=_finite(tally.last_avoiding_s[g]), deadlock=bool(open_s[g] >= deadlock_open_s),
            back_on_track_s=None if off_track[g] >= last_step else max(0.0, float(off_track[g])),
            tracks_close_s=_finite(tally.tracks_close_s[g]),
            conflicts=int(tally.conflicts[g]), open_conflict_s=_finite(open_s[g]),
            silent_aircraft=len(e.raw.get("silence", {}).get("ids", [])),
            **_intruder_figures(swarm, g, e),
        ))
    return out


def _intruder_figures(swarm: Swarms, g: int, e: Encounter) -> dict:
    traffic = swarm.traffic
    if not e.raw.get("intruders") or not traffic:
        return {}
    speed = float(np.hypot(*e.raw["intruders"][0]["trajectory"]["velocity_m_s"]))
    return {"intruder_speed_ratio": speed / traffic.guarantee_speed_m_s,
            "min_intruder_m": _finite(traffic.min_distance_m[g]), "intruder_loss_steps": int(traffic.loss_steps[g]),
            "intruder_barrier_steps": int(traffic.barrier_violation_steps[g])}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
