"""Aircraft whose agent falls silent in the batch simulator (``sim_bridge/batch/silence.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.batch.engine import Swarms
from sim_bridge.batch.silence import Silence, orbit_radius_m
from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.runner import fly_encounters
from sim_bridge.campaign.spec import load_spec
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import scenario_from_dict
from swarm_agent.core.neighbours import ghost_stray_m
from tests.conftest import CONFIG

SPEC = load_spec(CONFIG / "campaign" / "paper_types.toml", [
    'encounters.geometries=["head_on"]', "encounters.aircraft_max=2", 'encounters.types=["slow"]',
    "vehicle_types.slow.gamma_m_s=0.5"])
SILENT_AFTER_S = 20.0


def _fly(silence: dict, duration_s: float = 200.0):
    """Vehicle 1 of a head-on pair silent from SILENT_AFTER_S; per step: positions, its loiter point."""
    raw = dict(draw_encounter(SPEC, 0, 0).raw, silence=silence)
    swarm = Swarms([scenario_from_dict(raw, "silent")], [SPEC.radio], SPEC.step_s, SPEC.batch, SPEC.margins)
    trace = []
    for _ in range(int(duration_s / SPEC.step_s)):
        _, out = swarm.control()
        trace.append((swarm.t_s, swarm.position.copy(), swarm.loiter_point[0].copy(), swarm.silent[0]))
        swarm.advance(out)
    return swarm, trace


@pytest.fixture(scope="module")
def flown():
    return _fly({"ids": [1], "after_s": SILENT_AFTER_S})


def test_a_silent_aircraft_stays_within_its_ghost_stray_of_the_loiter_point_and_orbits_it(flown):
    swarm, trace = flown
    v, limit = swarm.gains.speed_m_s[0], swarm.gains.turn_rate_limit_rad_s[0]
    radius = float(orbit_radius_m(0.0, v, limit))
    stray = ghost_stray_m(v, swarm.model.setpoint_lapse_s, swarm.model.reposition_period_s, radius, v / limit)
    away = [np.hypot(*(p[0] - loiter)) for t, p, loiter, silent in trace if silent]
    assert max(away) <= stray
    assert away[-1] == pytest.approx(radius, rel=0.1)


def test_a_silent_aircraft_flies_its_last_setpoint_until_it_lapses(flown):
    swarm, trace = flown
    lapse_end = SILENT_AFTER_S + swarm.model.setpoint_lapse_s
    during = [p[0] for t, p, _, _ in trace if SILENT_AFTER_S <= t <= lapse_end]
    turned = np.diff(np.unwrap(np.arctan2(*np.diff(during, axis=0).T[::-1])))
    assert np.ptp(turned) < 1e-6  # one constant turn rate: the setpoint it last had


def test_its_peer_keeps_clear_of_its_ghost(flown):
    swarm, trace = flown
    closest = min(np.hypot(*(p[0] - p[1])) for _, p, _, _ in trace)
    assert closest > swarm.geometry.safe_distance_m
    assert swarm.view.ghost_links > 0


def test_a_silent_aircraft_is_not_judged_for_tracking_its_frozen_auxiliary(flown):
    swarm, _ = flown
    assert swarm.tally.max_aux_offset_m[0] <= swarm.gains.r_b_m[0] * (1 + 1e-9)  # Remark 4.1 starts it at r_B


def test_a_silence_naming_no_vehicle_of_the_scenario_is_refused():
    with pytest.raises(ConfigError) as err:
        _fly({"ids": [7], "after_s": 1.0}, duration_s=1.0)
    assert "silence.ids" in str(err.value)


@pytest.mark.slow
def test_campaign_encounters_with_a_silent_aircraft_keep_separation():
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml", [
        "encounters.silent_probability=1.0", 'encounters.types=["slow"]', "campaign.duration_s=300",
        "encounters.aircraft_max=4", "campaign.law=budget", "vehicle_types.slow.gamma_m_s=0.675"])
    encounters = [draw_encounter(spec, 1, i) for i in range(8)]
    assert all(len(e.raw["silence"]["ids"]) == 1 and 0 < e.raw["silence"]["after_s"] < 300 for e in encounters)
    outcomes = fly_encounters(spec, encounters)
    assert all(o.silent_aircraft == 1 and o.separation_loss_steps == 0 for o in outcomes)


def test_a_stale_after_no_longer_than_a_live_peers_states_age_is_refused_naming_it():
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml", ["radio.latency_s=0.5", "batch.peer_stale_after_s=0.5"])
    with pytest.raises(ConfigError) as err:
        Swarms([draw_encounter(spec, 0, 0).scenario], [spec.radio], spec.step_s, spec.batch, spec.margins)
    assert "batch.peer_stale_after_s" in str(err.value)


@pytest.mark.parametrize("ids", [3, "3", [1.5]])
def test_silence_ids_that_are_not_a_list_of_ids_are_refused_naming_them(ids):
    with pytest.raises(ConfigError, match="silence.ids"):
        Silence.from_dict({"ids": ids})
