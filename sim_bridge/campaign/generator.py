"""Encounters drawn from a campaign spec: each one a complete scenario, reproducible from
(seed, index) alone, whatever else is drawn or in what order.

Every aircraft starts on its desired track, heading along it; the tracks are placed so that
the Remark 4.1 auxiliaries start farther apart than r^alpha (Theorem 5.1's premise) with the
clearance ``c = 1.1 (r^alpha + 2 max r_B)`` between starts, and so that they meet at a time T
no later than ``meet_fraction_max`` of the duration:

* ``crossing``: n straight tracks through one point, evenly spread in direction (each jittered
  by up to a quarter of the spread), all at the point at T;
* ``head_on``: two groups on one line flying at each other, in trail c apart, the leaders
  meeting at T;
* ``overtaking``: one track, one direction, c apart, the slower ahead;
* ``converging``: directions spread as for crossing, towards points within R/2 of the centre,
  reached at times within 25 % of T;
* ``random_waypoints``: polylines from starts spread on a circle through three random points
  inside it.

Where the drawn placement still starts two auxiliaries within r^alpha (converging, random
waypoints), T is stretched by 25 % and the encounter drawn again, up to ``MAX_TRIES`` times.

With ``[margins] apply`` the radii are those flown, r^alpha' and r_B' (``core.margins``): the
auxiliaries start outside the inflated r^alpha', Theorem 5.1's premise for the radii flown.

With ``silent_probability`` an encounter has, with that chance, one aircraft whose agent falls
silent at a time within [T/2, T], as the tracks close (``[silence]``, ``sim_bridge.batch.silence``).

With ``intruder_probability`` an encounter has, with that chance, one intruder (``[[intruders]]``,
docs/controller.md section 13) at the swarm's altitude on a straight line in a random direction,
through a point within R/4 of the centre at a time within 25 % of T, at a speed of its ratio to
Theorem 13.1's bound drawn log-uniform in [``intruder_speed_ratio_min``, ``_max``]. Its start must
be ``CLEARANCE`` h_I clear of every auxiliary (the theorem's premise, with room): the line is drawn
again, up to ``MAX_TRIES`` times, then its start moved back along it until it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sim_bridge.campaign.spec import CampaignSpec
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.config.scenario import Scenario, initial_state, scenario_from_dict
from swarm_agent.core.params import check_initial_aux

CLEARANCE = 1.1
MAX_TRIES = 8
_STRETCH = 1.25


@dataclass(frozen=True)
class Encounter:
    index: int
    geometry: str
    raw: dict[str, Any]  # the scenario's tables: what ``swarm-sim batch`` replays
    scenario: Scenario


def encounter_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng([seed, index])


def draw_encounter(spec: CampaignSpec, seed: int, index: int) -> Encounter:
    """Encounter ``index`` of the campaign with ``seed``."""
    rng = encounter_rng(seed, index)
    e = spec.encounters
    geometry = str(rng.choice(e.geometries))
    n = int(rng.integers(e.aircraft_min, e.aircraft_max + 1))
    types = [str(t) for t in rng.choice(spec.types, size=n)]
    speeds = np.array([spec.vehicle_types[t].desired_speed_m_s for t in types]) * rng.uniform(e.speed_fraction_min, 1.0, n)
    radio_seed = int(rng.integers(0, 2**31))
    r_alpha, max_r_b = _flown_radii(spec)
    clearance = CLEARANCE * (r_alpha + 2.0 * max_r_b)
    meet_s = _meet_time_s(geometry, n, speeds, clearance, max_r_b)
    latest = e.meet_fraction_max * spec.campaign.duration_s
    for _ in range(MAX_TRIES):
        if meet_s > latest:
            break
        tracks = _PLACEMENTS[geometry](rng, n, speeds, meet_s, clearance, spec.geometry.comm_range_m)
        raw = _scenario_tables(spec, index, geometry, types, tracks, radio_seed, seed)
        scenario = scenario_from_dict(raw, raw["scenario"]["name"])
        try:
            state = initial_state(scenario)
        except ConfigError as exc:
            if any(v.rule != "initial_aux_separation" for v in exc.violations):
                raise
            meet_s *= _STRETCH
            continue
        if r_alpha > spec.geometry.r_alpha_m and check_initial_aux(scenario.ids, state.aux_position_m,
                                                                   replace(spec.geometry, r_alpha_m=r_alpha)):
            meet_s *= _STRETCH
            continue
        if e.silent_probability and rng.uniform() < e.silent_probability:
            raw["silence"] = {"ids": [int(rng.integers(1, n + 1))], "after_s": float(meet_s * rng.uniform(0.5, 1.0))}
            scenario = scenario_from_dict(raw, raw["scenario"]["name"])
        if e.intruder_probability and rng.uniform() < e.intruder_probability:
            raw["intruders"] = [_intruder(rng, spec, meet_s, state.aux_position_m, max_r_b)]
            scenario = scenario_from_dict(raw, raw["scenario"]["name"])
        return Encounter(index, geometry, raw, scenario)
    raise ConfigError([Violation("duration", (
        f"encounter {index} ({geometry}, {n} aircraft) needs its tracks to meet at {meet_s:.0f} s to start them apart, "
        f"later than encounters.meet_fraction_max x campaign.duration_s = {latest:.0f} s: a longer duration, fewer "
        "aircraft or a smaller r_B would make it possible"))], "campaign spec")


INTRUDER_ICAO = 0xA1A1A1


def _intruder(rng, spec: CampaignSpec, meet_s: float, aux: np.ndarray, max_r_b: float) -> dict[str, Any]:
    """One ``[[intruders]]`` entry crossing the encounter (the module's docstring)."""
    e = spec.encounters
    ratio = math.exp(rng.uniform(math.log(e.intruder_speed_ratio_min), math.log(e.intruder_speed_ratio_max)))
    speed = ratio * spec.intruder_bound_m_s
    clear = CLEARANCE * float(spec.traffic.radii(spec.geometry, np.array([max_r_b]))[1][0])
    for _ in range(MAX_TRIES):
        direction = _unit(rng.uniform(0.0, 2.0 * math.pi))
        across = np.array([-direction[1], direction[0]]) * rng.uniform(-0.25, 0.25) * spec.geometry.comm_range_m
        start = across - speed * meet_s * rng.uniform(0.75, 1.25) * direction
        if np.hypot(*(aux - start).T).min() > clear:
            break
    while np.hypot(*(aux - start).T).min() <= clear:
        start = start - clear * direction
    return {"icao_address": INTRUDER_ICAO, "altitude_m": AgentSettings().altitude_m,
            "trajectory": _line(start, speed * direction)}


def _flown_radii(spec: CampaignSpec) -> tuple[float, float]:
    """(r^alpha, max r_B) the controller flies: the spec's, or with ``[margins] apply`` the inflated
    ones (those that leave no band are refused where the encounter is flown, ``Swarms``)."""
    if not spec.margins.apply:
        return spec.geometry.r_alpha_m, spec.max_r_b_m
    from sim_bridge.batch.engine import batch_conditions
    from swarm_agent.core.margins import check_margins, margins
    from swarm_agent.core.params import ControlGains

    found = margins(spec.geometry, ControlGains.of(list(spec.vehicle_types.values())),
                    batch_conditions(spec.step_s, spec.batch, spec.radio, spec.margins), spec.campaign.heading_law)
    if check_margins(found):
        return spec.geometry.r_alpha_m, spec.max_r_b_m
    return found.geometry.r_alpha_m, max(found.r_b_m)


def _meet_time_s(geometry: str, n: int, speeds: np.ndarray, clearance: float, max_r_b: float) -> float:
    """When the tracks meet: late enough that the starts are ``clearance`` apart."""
    slowest = float(speeds.min())
    if geometry in ("head_on", "overtaking"):
        return (max_r_b + 0.5 * clearance) / slowest
    # starts on rays at least g = pi/n apart (the even spread less its jitter), each at least D
    # from the centre: two of them are at least D sin(g) apart whatever their radii
    return (max_r_b + clearance / math.sin(min(math.pi / n, 0.5 * math.pi))) / slowest


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _line(start: np.ndarray, velocity: np.ndarray) -> dict:
    return {"kind": "line", "start_m": [float(start[0]), float(start[1])],
            "velocity_m_s": [float(velocity[0]), float(velocity[1])]}


def _spread(rng, n: int) -> np.ndarray:
    """n directions evenly spread, each jittered by up to a quarter of the spread, in random order."""
    spread = 2.0 * math.pi / n
    return rng.permutation(rng.uniform(0.0, 2.0 * math.pi) + spread * np.arange(n) + rng.uniform(-0.25, 0.25, n) * spread)


def _crossing(rng, n, speeds, meet_s, clearance, comm_range_m):
    return [(_line(-s * meet_s * _unit(a), s * _unit(a)), a) for s, a in zip(speeds, _spread(rng, n))]


def _head_on(rng, n, speeds, meet_s, clearance, comm_range_m):
    axis = rng.uniform(0.0, 2.0 * math.pi)
    out = []
    for k, s in enumerate(speeds):
        direction = axis if k % 2 == 0 else axis + math.pi
        behind = (k // 2) * clearance  # in trail behind its group's leader
        out.append((_line(-(float(speeds.min()) * meet_s + behind) * _unit(direction), s * _unit(direction)), direction))
    return out


def _overtaking(rng, n, speeds, meet_s, clearance, comm_range_m):
    axis = rng.uniform(0.0, 2.0 * math.pi)
    place = np.argsort(np.argsort(speeds, kind="stable"), kind="stable")  # the slowest ahead, at place 0
    return [(_line(-k * clearance * _unit(axis), s * _unit(axis)), axis) for k, s in zip(place, speeds)]


def _converging(rng, n, speeds, meet_s, clearance, comm_range_m):
    out = []
    for s, a in zip(speeds, _spread(rng, n)):
        point = 0.5 * comm_range_m * math.sqrt(rng.uniform()) * _unit(rng.uniform(0.0, 2.0 * math.pi))
        arrive = meet_s * rng.uniform(0.75, 1.25)
        out.append((_line(point - s * arrive * _unit(a), s * _unit(a)), a))
    return out


def _random_waypoints(rng, n, speeds, meet_s, clearance, comm_range_m):
    out = []
    for s, a in zip(speeds, _spread(rng, n)):
        radius = s * meet_s
        start = radius * _unit(a + math.pi)
        inside = [0.6 * radius * math.sqrt(rng.uniform()) * _unit(rng.uniform(0.0, 2.0 * math.pi)) for _ in range(3)]
        points = [start, *inside]
        first_leg = inside[0] - start
        out.append(({"kind": "polyline", "waypoints_m": [[float(p[0]), float(p[1])] for p in points],
                     "speed_m_s": float(s)}, math.atan2(first_leg[1], first_leg[0])))
    return out


_PLACEMENTS = {"crossing": _crossing, "head_on": _head_on, "overtaking": _overtaking,
               "converging": _converging, "random_waypoints": _random_waypoints}


def _scenario_tables(spec: CampaignSpec, index: int, geometry: str, types: list[str], tracks, radio_seed: int,
                     seed: int) -> dict[str, Any]:
    c = spec.campaign
    return {
        "scenario": {"name": f"{c.name}-{index:06d}", "duration_s": c.duration_s, "step_s": spec.step_s, "law": c.law,
                     "heading_law": c.heading_law,
                     "description": f"{geometry}, {len(types)} aircraft: encounter {index} of campaign {c.name!r}, seed {seed}"},
        "swarm": dict(spec.raw["swarm"]),
        "vehicle_types": {t: dict(spec.raw["vehicle_types"][t]) for t in sorted(set(types))},
        "vehicles": [{"id": k + 1, "type": t, "initial_heading_rad": float(math.remainder(heading, 2 * math.pi)),
                      "trajectory": trajectory} for k, (t, (trajectory, heading)) in enumerate(zip(types, tracks))],
        "radio": {**dict(spec.raw.get("radio", {})), "seed": radio_seed},
        "batch": dict(spec.raw.get("batch", {})),
        "margins": dict(spec.raw.get("margins", {})),
        "traffic": dict(spec.raw.get("traffic", {})),
    }
