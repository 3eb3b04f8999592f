"""Wind and gusts in the batch simulator (``sim_bridge/batch/air.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.batch.air import Air, heading_rate
from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.runner import fly_chunk, fly_encounters
from sim_bridge.campaign.spec import load_spec
from swarm_agent.core.frames import wrap_pi
from tests.conftest import CONFIG

SPEC = CONFIG / "campaign" / "paper_types.toml"
DT = 0.05


def _air(speed=0.0, from_deg=0.0, turbulence=0.0, n=1, seed=3):
    return Air(speed, from_deg, turbulence, DT, np.arange(1, n + 1), np.full(n, seed, dtype=np.uint64))


def test_a_wind_from_the_north_carries_an_aircraft_flying_east_to_the_south():
    course, ground_speed = _air(1.0, 0.0).course(np.array([0.0]), np.array([2.0]))
    assert course[0] == pytest.approx(math.atan2(-1.0, 2.0))
    assert ground_speed[0] == pytest.approx(math.sqrt(5.0))


@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 360.0), st.floats(0.0, 1.2), st.floats(-0.3, 0.3))
def test_the_heading_rate_turns_the_course_at_the_rate_asked(heading, from_deg, wind, omega):
    air, v, h = _air(wind, from_deg), np.array([2.0]), 1e-4
    course, ground_speed = air.course(np.array([heading]), v)
    rate = heading_rate(np.array([omega]), course, ground_speed, np.array([heading]), v, np.array([10.0]))
    later, _ = air.course(np.array([heading]) + rate * h, v)
    assert wrap_pi(later[0] - course[0]) / h == pytest.approx(omega, abs=1e-3)


def test_the_heading_rate_stays_within_the_turn_rate_limit():
    air, v = _air(1.5, 90.0), np.array([2.0])
    course, ground_speed = air.course(np.array([math.pi]), v)  # wind behind: the heading rate needed exceeds omega
    rate = heading_rate(np.array([1.0]), course, ground_speed, np.array([math.pi]), v, np.array([0.5]))
    assert rate[0] == 0.5


def test_gusts_have_the_standard_deviation_asked():
    air = _air(turbulence=2.0, n=200)
    speeds = []
    for step in range(300):
        air.blow(step)
        speeds.append(np.hypot(*air.gust_en_m_s.T))
    assert np.sqrt(np.mean(np.square(speeds))) == pytest.approx(2.0, rel=0.05)


def test_a_vehicles_gusts_do_not_depend_on_the_company_it_flies_in():
    alone, together = _air(turbulence=1.0, n=1), _air(turbulence=1.0, n=3)
    for step in range(20):
        alone.blow(step)
        together.blow(step)
        assert np.array_equal(alone.gust_en_m_s[0], together.gust_en_m_s[0])


WINDY = ["batch.wind_speed_m_s=0.3", "batch.wind_from_deg=200", "batch.wind_turbulence_m_s=0.2",
         "campaign.duration_s=300"]


@pytest.mark.slow
def test_an_encounter_in_wind_and_gusts_flown_in_a_chunk_has_the_outcome_it_has_alone():
    spec = load_spec(SPEC, WINDY)
    chunk = fly_chunk(spec, 2, range(4))
    assert fly_encounters(spec, [draw_encounter(spec, 2, 2)])[0] == chunk[2]


def _crossings_in_wind(wind_m_s, *types):
    spec = load_spec(SPEC, [f"batch.wind_speed_m_s={wind_m_s}", "batch.wind_from_deg=200", "batch.wind_turbulence_m_s=0.1",
                            "campaign.duration_s=400", "campaign.law=budget", 'encounters.geometries=["crossing"]', *types])
    return fly_chunk(spec, 0, range(6))


@pytest.mark.slow
def test_in_a_wind_within_their_speed_margin_aircraft_stay_within_r_b_and_apart():
    # v^d + kappa^o + kappa^alpha <= v - w (docs/controller.md section 9): 1.30 <= 1.35 and 1.79 <= 1.85
    outcomes = _crossings_in_wind(0.15, "vehicle_types.slow.desired_speed_m_s=0.8", "vehicle_types.fast.desired_speed_m_s=1.6",
                                  "vehicle_types.slow.gamma_m_s=0.5", "vehicle_types.fast.gamma_m_s=0.8")
    assert not any(o.failed for o in outcomes)


@pytest.mark.slow
def test_table_i_with_no_speed_margin_leaves_r_b_in_a_wind():
    outcomes = _crossings_in_wind(0.3, "vehicle_types.slow.gamma_m_s=0.675", "vehicle_types.fast.gamma_m_s=0.97")
    assert sum(o.excursions for o in outcomes) > 0
