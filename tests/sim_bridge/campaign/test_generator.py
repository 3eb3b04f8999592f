"""Encounters drawn from a spec (``sim_bridge/campaign/generator.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.spec import GEOMETRIES, load_spec
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import initial_state
from tests.conftest import CONFIG

PAPER = load_spec(CONFIG / "campaign" / "paper_types.toml")
FIXEDWING = load_spec(CONFIG / "campaign" / "fixedwing.toml")


def _only(spec, geometry: str, n: int):
    return load_spec(CONFIG / "campaign" / f"{spec.campaign.name}.toml",
                     [f'encounters.geometries=["{geometry}"]', f"encounters.aircraft_min={n}",
                      f"encounters.aircraft_max={n}"])


@settings(max_examples=60, deadline=None)
@given(spec=st.sampled_from([PAPER, FIXEDWING]), seed=st.integers(0, 2**31), index=st.integers(0, 10**6))
def test_every_encounter_is_a_valid_scenario_whose_auxiliaries_start_apart(spec, seed, index):
    e = draw_encounter(spec, seed, index)
    s = e.scenario
    assert spec.encounters.aircraft_min <= len(s.vehicles) <= spec.encounters.aircraft_max
    assert e.geometry in spec.encounters.geometries
    state = initial_state(s)  # refuses auxiliaries within r^alpha
    assert len(state.aux_position_m) == len(s.vehicles)
    for v in s.vehicles:
        assert v.trajectory.max_speed_m_s() <= v.params.desired_speed_m_s + 1e-9
        assert np.allclose(v.initial_position_m, v.trajectory.position(0.0))


@given(seed=st.integers(0, 2**31), index=st.integers(0, 10**6))
def test_the_same_seed_and_index_draw_the_same_encounter(seed, index):
    assert draw_encounter(PAPER, seed, index).raw == draw_encounter(PAPER, seed, index).raw


def test_different_indices_draw_different_encounters():
    drawn = [draw_encounter(PAPER, 0, i).raw["vehicles"] for i in range(20)]
    assert all(drawn[i] != drawn[j] for i in range(20) for j in range(i))


@pytest.mark.parametrize("n", [2, 5, 8])
def test_crossing_tracks_all_pass_one_point_at_one_time(n):
    e = draw_encounter(_only(PAPER, "crossing", n), 3, 0)
    t = [-np.dot(v.trajectory.position(0.0), v.trajectory.velocity(0.0)) / np.dot(*2 * [v.trajectory.velocity(0.0)])
         for v in e.scenario.vehicles]
    assert np.allclose(t, t[0])
    assert all(np.allclose(v.trajectory.position(t[0]), 0.0, atol=1e-9) for v in e.scenario.vehicles)


def test_head_on_tracks_lie_on_one_line_in_two_opposite_directions():
    e = draw_encounter(_only(PAPER, "head_on", 6), 5, 0)
    directions = [v.trajectory.velocity(0.0) / np.hypot(*v.trajectory.velocity(0.0)) for v in e.scenario.vehicles]
    assert all(abs(abs(np.dot(directions[0], d)) - 1) < 1e-12 for d in directions)
    assert {round(float(np.dot(directions[0], d))) for d in directions} == {1, -1}
    for v in e.scenario.vehicles:
        start = v.trajectory.position(0.0)
        assert abs(directions[0][0] * start[1] - directions[0][1] * start[0]) < 1e-9


def test_overtaking_puts_the_slower_ahead_on_one_track():
    e = draw_encounter(_only(PAPER, "overtaking", 5), 11, 0)
    u = e.scenario.vehicles[0].trajectory.velocity(0.0)
    u = u / np.hypot(*u)
    ahead = sorted(e.scenario.vehicles, key=lambda v: -np.dot(v.trajectory.position(0.0), u))
    speeds = [np.hypot(*v.trajectory.velocity(0.0)) for v in ahead]
    assert speeds == sorted(speeds)


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_every_geometry_can_be_drawn_with_sixteen_aircraft(geometry):
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml",
                     [f'encounters.geometries=["{geometry}"]', "encounters.aircraft_min=16",
                      "encounters.aircraft_max=16", "campaign.duration_s=1200"])
    assert len(draw_encounter(spec, 0, 0).scenario.vehicles) == 16


def test_a_duration_too_short_to_start_the_aircraft_apart_is_refused_naming_it():
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml", ["campaign.duration_s=60"])
    with pytest.raises(ConfigError, match="campaign.duration_s") as exc:
        draw_encounter(spec, 0, 0)
    assert exc.value.violations[0].rule == "duration"


def test_headings_are_wrapped_into_minus_pi_pi():
    for i in range(30):
        for v in draw_encounter(PAPER, 1, i).scenario.vehicles:
            assert -math.pi <= v.initial_heading_rad <= math.pi
