"""Flying a campaign's encounters (``sim_bridge/campaign/runner.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.runner import fly_chunk, fly_encounters
from sim_bridge.campaign.spec import load_spec
from swarm_agent.core.trajectories import DesiredTracks
from tests.conftest import CONFIG

SPEC = CONFIG / "campaign" / "paper_types.toml"


@pytest.mark.slow
def test_an_encounter_flown_in_a_chunk_has_the_outcome_it_has_alone():
    spec = load_spec(SPEC, ["campaign.duration_s=300", "radio.loss_probability=0.2", "radio.latency_s=0.1",
                            "radio.jitter_s=0.05", "batch.turn_delay_s=0.1", "batch.wind_speed_m_s=0.2",
                            "batch.wind_turbulence_m_s=0.1", "encounters.silent_probability=0.5"])
    chunk = fly_chunk(spec, 4, range(10, 16))
    alone = fly_encounters(spec, [draw_encounter(spec, 4, 13)])
    assert [o.index for o in chunk] == list(range(10, 16))
    assert chunk[3] == alone[0]


def test_on_crossings_the_paper_gamma_deadlocks_most_and_gamma_at_its_bound_resolves_them():
    # Table I's gamma = 0.02 m/s leaves multi-aircraft conflicts turning round each other
    crossings = ["encounters.aircraft_min=4", 'encounters.geometries=["crossing", "converging"]']
    paper = fly_chunk(load_spec(SPEC, crossings), 0, range(12))
    bound = fly_chunk(load_spec(SPEC, [*crossings, "vehicle_types.slow.gamma_m_s=1.35",
                                       "vehicle_types.fast.gamma_m_s=1.94"]), 0, range(12))
    assert sum(o.deadlock for o in paper) >= 9
    assert sum(o.deadlock for o in bound) == 0
    assert not any(o.failed for o in paper + bound)


def test_a_conflict_open_at_the_end_is_a_deadlock_only_once_open_for_deadlock_open_s():
    # encounter 46: eight aircraft whose second conflict opened some 40 s before the end
    overrides = ["campaign.duration_s=300"]
    (young,) = fly_chunk(load_spec(SPEC, [*overrides, "campaign.deadlock_open_s=60"]), 0, range(46, 47))
    (old,) = fly_chunk(load_spec(SPEC, [*overrides, "campaign.deadlock_open_s=30"]), 0, range(46, 47))
    assert young.conflicts == old.conflicts == 2
    assert 30.0 <= young.open_conflict_s == old.open_conflict_s < 60.0
    assert not young.deadlock and old.deadlock


@pytest.mark.slow
def test_a_turn_that_lags_far_behind_its_command_takes_aircraft_beyond_r_b_and_is_counted():
    spec = load_spec(SPEC, ["batch.turn_delay_s=3.0", "batch.turn_lag_s=1.0", "encounters.aircraft_min=6",
                            'encounters.geometries=["crossing"]'])
    outcomes = fly_chunk(spec, 0, range(4))
    assert any(o.excursions for o in outcomes)
    assert all((o.excursions > 0) == (o.max_aux_offset_ratio > 1 + 1e-9) for o in outcomes)
    assert all(o.failed for o in outcomes if o.excursions)


def _bot_spec(overrides: list[str]):
    """A vehicle designed for the margins of a 20 Hz loop, a 0.6 s turn response and peer states up
    to 0.65 s old (swarm-sim design --aircraft bot:speed=2,bank=15 --safe-distance 10 --control-rate 20
    --turn-response 0.6 --peer-age 0.65): it meets eq. 18 and the margins' conditions, and its range
    leaves the inflated radii a band."""
    import tomllib
    from dataclasses import asdict

    from sim_bridge.campaign.spec import spec_from_dict
    from swarm_agent.config.scenario import apply_overrides
    from swarm_agent.core.design import AircraftLimits, design_swarm
    from swarm_agent.core.margins import Conditions
    design = design_swarm([AircraftLimits("bot", 2.0, 15.0)], safe_distance_m=10.0,
                          margin_conditions=Conditions(0.05, 0.6, 0.0, 0.65))
    raw = tomllib.loads(SPEC.read_text())
    raw["swarm"] = asdict(design.geometry)
    raw["vehicle_types"] = {"bot": asdict(design.vehicle_types["bot"])}
    raw["campaign"]["duration_s"] = 1800.0  # the starts are r^alpha' + 2 r_B' apart: they meet late
    raw["encounters"].update(types=["bot"], aircraft_min=4, aircraft_max=6, geometries=["crossing", "converging"])
    apply_overrides(raw, overrides)
    return spec_from_dict(raw)


@pytest.mark.slow
@pytest.mark.parametrize("degraded", [
    ["batch.turn_lag_s=0.3", "batch.turn_delay_s=0.3"],
    ["radio.latency_s=0.5", "radio.loss_probability=0.5"],
    ["batch.turn_lag_s=0.3", "batch.turn_delay_s=0.3", "radio.latency_s=0.3", "radio.loss_probability=0.3"],
], ids=["slow_turn", "late_lossy_radio", "both"])
def test_with_margins_a_designed_vehicle_with_a_slow_turn_or_a_late_lossy_radio_stays_within_every_bound(degraded):
    outcomes = fly_chunk(_bot_spec([*degraded, "margins.apply=true"]), 0, range(2))
    assert all(o.excursions == 0 and o.max_aux_offset_ratio <= 1.0 for o in outcomes)  # within r_B'
    assert all(o.separation_loss_steps == 0 and o.aux_violation_steps == 0 for o in outcomes)
    assert all(o.min_separation_m is not None for o in outcomes)  # they did meet


def test_within_the_speed_budget_every_crossing_is_back_on_track_sooner_than_with_eq23():
    at_bound = ["encounters.aircraft_min=4", 'encounters.geometries=["crossing", "converging"]',
                "vehicle_types.slow.gamma_m_s=1.35", "vehicle_types.fast.gamma_m_s=1.94"]
    eq23 = fly_chunk(load_spec(SPEC, at_bound), 0, range(12))
    budget = fly_chunk(load_spec(SPEC, [*at_bound, "campaign.law=budget"]), 0, range(12))

    def back(o):
        return math.inf if o.back_on_track_s is None else o.back_on_track_s

    assert all(back(b) < back(e) for b, e in zip(budget, eq23))
    assert not any(o.deadlock or o.separation_loss_steps or o.aux_violation_steps for o in budget)


def test_the_last_time_two_desired_points_were_within_h_alpha_is_recorded():
    spec = load_spec(SPEC, ['encounters.geometries=["head_on"]', "encounters.aircraft_max=2"])
    encounter = draw_encounter(spec, 2, 0)
    tracks = DesiredTracks([v.trajectory for v in encounter.scenario.vehicles])
    close = [t for t in np.arange(0.0, spec.campaign.duration_s + spec.step_s / 2, spec.step_s)
             if np.hypot(*np.subtract(*tracks.evaluate(t)[0])) <= spec.geometry.h_alpha_m]
    (outcome,) = fly_encounters(spec, [encounter])
    assert close and outcome.tracks_close_s == pytest.approx(close[-1])


def test_table_i_types_refuse_the_margins_where_their_auxiliaries_are_as_fast_as_they_are():
    from swarm_agent.config.errors import ConfigError

    spec = load_spec(SPEC, ["margins.apply=true"])
    with pytest.raises(ConfigError) as refused:
        fly_encounters(spec, [draw_encounter(spec, 0, 0)])
    assert "margin_heading" in {v.rule for v in refused.value.violations}


def test_the_shipped_margins_spec_keeps_every_inflated_bound_on_table_i_types():
    spec = load_spec(CONFIG / "campaign" / "paper_types_margins.toml")
    assert spec.margins.apply
    outcomes = fly_chunk(spec, 0, range(24))
    assert not any(o.separation_loss_steps or o.aux_violation_steps or o.excursions for o in outcomes)
    assert max(o.max_aux_offset_ratio for o in outcomes) < 1.0
