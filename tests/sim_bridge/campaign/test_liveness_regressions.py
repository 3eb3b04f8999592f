"""Encounters a campaign once left in conflict, flown again with the budget law
(docs/controller.md section 11)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.batch.engine import BatchModel, Swarms
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import scenario_from_dict

DATA = Path(__file__).parent / "data"


def _fly(name: str, law: str) -> Swarms:
    raw = tomllib.loads((DATA / name).read_text())
    raw["scenario"]["law"] = law
    scenario = scenario_from_dict(raw, name)
    swarm = Swarms([scenario], [RadioParams(**raw["radio"])], scenario.step_s, BatchModel.from_dict(raw["batch"]))
    swarm.fly(int(round(scenario.duration_s / scenario.step_s)))
    return swarm


@pytest.mark.slow
def test_the_fixedwing_cluster_of_encounter_267_resolves_and_every_aircraft_gets_back_on_track():
    # six fixed-wings on random waypoints: their tracks are h^alpha apart from 3526 s on, but with
    # eq. 23's sense alone aircraft 1, pinned between neighbours it grazed, fell 20 km behind its track
    swarm = _fly("fixedwing-000267.toml", "budget")
    tally, end_s = swarm.tally, 4800.0
    assert tally.tracks_close_s[0] < 0.75 * end_s  # judged for liveness
    assert tally.last_avoiding_s.max() < 0.75 * end_s  # resolved before the judged quarter
    assert tally.last_off_track_s.max() < end_s - 600.0  # every aircraft back within r_B of z^d
    assert tally.separation_violations[0] == 0
    assert tally.aux_violations[0] == 0
    assert np.all(tally.max_aux_offset_m <= swarm.r_b_bound_m * (1.0 + 1e-9))


def test_eq23_at_its_bound_leaves_encounter_267_off_track_at_the_end():
    swarm = _fly("fixedwing-000267.toml", "eq23")
    assert swarm.tally.separation_violations[0] == 0
    assert swarm.tally.last_off_track_s.max() >= 4800.0 - 0.05
