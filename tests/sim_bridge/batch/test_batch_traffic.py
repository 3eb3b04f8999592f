"""Intruders in the batch simulator (``sim_bridge.batch.traffic``): flown on their own tracks,
heard once a second and predicted, avoided by the intruder rule (docs/controller.md section 13)
and tallied against the true positions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.batch import kernel
from sim_bridge.batch.engine import Swarms
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import scenario_from_dict

BOT = {"speed_m_s": 2.0, "turn_rate_limit_rad_s": 1.3138419739773346, "desired_speed_m_s": 1.0, "r_phi_m": 22.5,
       "r_b_m": 22.5, "kappa_o_m_s": 0.5, "kappa_alpha_m_s": 0.4, "k_heading_rad_s": 0.26276839479546693,
       "gamma_m_s": 0.75}  # swarm-sim design --aircraft bot:speed=2,bank=15,desired=1.0 --heading-law standoff


def _scenario(intruders, duration_s=400.0):
    vehicles = []
    for k in range(4):
        a = 0.5 * math.pi * k
        vehicles.append({"id": k + 1, "type": "bot", "initial_heading_rad": math.remainder(a, 2 * math.pi),
                         "trajectory": {"kind": "line", "start_m": [-150 * math.cos(a), -150 * math.sin(a)],
                                        "velocity_m_s": [math.cos(a), math.sin(a)]}})
    raw = {"scenario": {"name": "four", "duration_s": duration_s, "step_s": 0.05, "heading_law": "standoff"},
           "swarm": {"comm_range_m": 111.0, "safe_distance_m": 10.0, "r_alpha_m": 55.0, "R_alpha_m": 66.0,
                     "h_alpha_m": 60.5},
           "vehicle_types": {"bot": BOT}, "vehicles": vehicles, "intruders": intruders}
    return scenario_from_dict(raw, "four")


def _crossing(speed, altitude_m=100.0, track=None):
    # north through the swarm's crossing, there when the aircraft are (150 s)
    return {"icao_address": 0xABC001, "altitude_m": altitude_m,
            "trajectory": track or {"kind": "line", "start_m": [20.0, -150.0 * speed], "velocity_m_s": [0.0, speed]}}


def _flown(intruders, duration_s=400.0):
    swarm = Swarms([_scenario(intruders, duration_s)], [RadioParams()], 0.05)
    swarm.fly(int(duration_s / 0.05))
    return swarm


def test_a_swarm_with_intruders_flies_on_the_numpy_engine():
    swarm = Swarms([_scenario([_crossing(0.3)])], [RadioParams()], 0.05)
    assert swarm.traffic and not kernel.covers(swarm)


@pytest.mark.parametrize("speed", [0.2, pytest.param(0.4, marks=pytest.mark.slow)])
def test_an_intruder_within_the_bound_crossing_four_aircraft_is_kept_beyond_r_i(speed):
    swarm = _flown([_crossing(speed)])
    traffic = swarm.traffic
    assert traffic.guarantee_speed_m_s == pytest.approx(0.4)
    assert traffic.loss_steps[0] == 0 and traffic.barrier_violation_steps[0] == 0
    assert traffic.min_distance_m[0] > traffic.safe_distance_m
    assert swarm.tally.separation_violations[0] == 0 and swarm.tally.aux_violations[0] == 0


@pytest.mark.slow
def test_a_faster_intruder_is_sidestepped_and_the_peers_guarantee_holds():
    swarm = _flown([_crossing(3.0)])
    assert swarm.tally.separation_violations[0] == 0 and swarm.tally.aux_violations[0] == 0
    assert np.isfinite(swarm.traffic.min_distance_m[0])


def test_an_intruder_outside_the_altitude_band_is_neither_avoided_nor_tallied():
    swarm = Swarms([_scenario([_crossing(0.3, altitude_m=1000.0)])], [RadioParams()], 0.05)
    assert not swarm.traffic and kernel.covers(swarm)


def test_the_aircraft_know_an_intruder_as_heard_once_a_second_and_predicted_at_its_velocity():
    circle = {"kind": "circle", "centre_m": [0.0, 0.0], "radius_m": 100.0, "speed_m_s": 5.0}
    swarm = Swarms([_scenario([_crossing(0.0, track=circle)])], [RadioParams()], 0.05)
    traffic = swarm.traffic
    for t in (0.0, 0.5, 0.95, 1.0, 7.3):
        heard_s = math.floor(t + 1e-9)
        p0, v0 = traffic.tracks.evaluate(float(heard_s))
        position, velocity = traffic.heard(t)
        assert position[0] == pytest.approx(p0[0] + v0[0] * (t - heard_s))
        assert velocity[0] == pytest.approx(v0[0])
        truth, _ = traffic.tracks.evaluate(t)
        # a circle at 5 m/s, 0.25 m/s^2 inward: within a t^2 / 2 of the prediction
        assert np.hypot(*(truth[0] - position[0])) <= 0.5 * 0.25 * (t - heard_s) ** 2 + 1e-9
