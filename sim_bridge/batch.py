"""In-process N-aircraft simulator on swarm_agent.core.control: fixed step, deterministic.

Each step: desired tracks -> neighbour links (k-d tree on the true positions, range R) ->
radio (loss, delay) -> controller for all rows at once -> integrate. The vehicles follow eq. 1
exactly over a step with the commanded (zero-order-held) turn rate; the controller's own
states z^o, z^alpha are integrated by forward Euler, as the agent daemon does at its ticks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sim_bridge.radio import DelayedNeighbourView, LinkModel, RadioParams
from sim_bridge.recording import RunRecord, RunRecorder
from swarm_agent.core.control import advance_auxiliary, control_step
from swarm_agent.core.frames import wrap_pi
from swarm_agent.config.scenario import Scenario, initial_state

_OMEGA_EPS = 1e-9


def advance_unicycle(position, heading_rad, speed_m_s, turn_rate_rad_s, dt_s):
    """Exact solution of eq. 1 over dt for a constant turn rate.

    The arc's chord has length v dt sin(h)/h along the mid-step heading phi + h, h = omega dt / 2
    (a straight line when omega = 0, where sinc is 1).
    """
    half_turn = 0.5 * dt_s * turn_rate_rad_s
    chord = speed_m_s * dt_s * np.sinc(half_turn / np.pi)
    mid = heading_rad + half_turn
    moved = np.empty_like(position)
    moved[:, 0] = position[:, 0] + chord * np.cos(mid)
    moved[:, 1] = position[:, 1] + chord * np.sin(mid)
    return moved, wrap_pi(heading_rad + 2.0 * half_turn)


class NeighbourSearch:
    """Pairs of vehicles within range, O(N log N), with a Verlet list between k-d tree builds.

    Candidates are the pairs within ``range + skin`` at the last build. Vehicles fly at most
    ``max_speed`` each, so a pair's distance changes by at most 2 max_speed dt per step; until
    that adds up to ``skin`` no pair outside the candidates can be within range, and filtering
    the candidates by their true distance is exact.
    """

    def __init__(self, range_m: float, max_speed_m_s: float, dt_s: float, skin_fraction: float = 0.25):
        self.range_m = range_m
        self.skin_m = skin_fraction * range_m
        self._steps_valid = max(1, int(self.skin_m / (2.0 * max_speed_m_s * dt_s)))
        self._age = self._steps_valid
        self._a = self._b = np.empty(0, dtype=np.intp)
        self.builds = 0

    def pairs(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i, j, squared distance) for every pair i < j within range."""
        if self._age >= self._steps_valid:
            candidates = cKDTree(position).query_pairs(self.range_m + self.skin_m, output_type="ndarray")
            self._a, self._b = candidates[:, 0].copy(), candidates[:, 1].copy()
            self._age = 0
            self.builds += 1
        self._age += 1
        dx = position[self._a, 0] - position[self._b, 0]
        dy = position[self._a, 1] - position[self._b, 1]
        d2 = dx * dx + dy * dy
        near = d2 <= self.range_m * self.range_m
        return self._a[near], self._b[near], d2[near]


def neighbour_links(position: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Directed links (receiver, sender) for every pair within range: O(N log N)."""
    pairs = cKDTree(position).query_pairs(range_m, output_type="ndarray")
    return _directed(pairs[:, 0], pairs[:, 1])


def _directed(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate((a, b)), np.concatenate((b, a))


@dataclass
class SafetyTally:
    """Step-exact separation figures, over every integration step (not only samples).

    Only pairs within communication range are looked at: a pair closer than r or auxiliaries
    closer than r_alpha is always within range, since r_alpha + 2 max r_B = r + 4 max r_B < R.
    """

    min_vehicle_m: float = np.inf
    min_vehicle_t_s: float = 0.0
    min_aux_m: float = np.inf
    separation_violations: int = 0
    aux_violations: int = 0

    def update(self, t_s, aux, a, b, vehicle_d2, r_m, r_alpha_m):
        if a.size == 0:
            return
        k = int(np.argmin(vehicle_d2))
        d_min = math.sqrt(vehicle_d2[k])
        dx = aux[a, 0] - aux[b, 0]
        dy = aux[a, 1] - aux[b, 1]
        aux_min = math.sqrt(float(np.min(dx * dx + dy * dy)))
        if d_min < self.min_vehicle_m:
            self.min_vehicle_m, self.min_vehicle_t_s = d_min, float(t_s)
        self.min_aux_m = min(self.min_aux_m, aux_min)
        self.separation_violations += d_min < r_m
        self.aux_violations += aux_min < r_alpha_m


@dataclass
class BatchResult:
    record: RunRecord
    radio_stats: dict = field(default_factory=dict)


def simulate(
    scenario: Scenario,
    *,
    duration_s: float | None = None,
    dt_s: float | None = None,
    radio: RadioParams | None = None,
    record_every_s: float = 0.1,
    progress: bool = False,
    record: bool = True,
) -> BatchResult:
    """Run ``scenario`` for ``duration_s`` with step ``dt_s`` (defaults from the scenario)."""
    duration = scenario.duration_s if duration_s is None else duration_s
    dt = scenario.step_s if dt_s is None else dt_s
    radio = radio or RadioParams()
    link = LinkModel(radio)
    geometry, law = scenario.geometry, scenario.law
    comm_range = geometry.comm_range_m if radio.range_m is None else radio.range_m
    gains = scenario.gains()
    tracks = scenario.tracks()
    state = initial_state(scenario)
    n = len(scenario.vehicles)
    position, heading = state.position_m.copy(), state.heading_rad.copy()
    aux, target = state.aux_position_m.copy(), state.target_m.copy()
    view = None if radio.ideal else DelayedNeighbourView(link, n, dt, scenario.ids)

    steps = int(round(duration / dt))
    sample_every = max(1, int(round(record_every_s / dt)))
    recorder = None
    if record:
        recorder = RunRecorder(
            scenario=scenario.name, mode="batch", step_s=dt, params=scenario.metrics_params(),
            ids=scenario.ids, r_b_m=gains.r_b_m, turn_rate_limit_rad_s=gains.turn_rate_limit_rad_s,
            n_samples=steps // sample_every + 1,
        )
    tally = SafetyTally()
    bar = _progress_bar(steps, scenario.name) if progress else None
    started = time.perf_counter()
    search = NeighbourSearch(comm_range, float(gains.speed_m_s.max()), dt)
    for step in range(steps + 1):
        t = step * dt
        desired, desired_dot = tracks.evaluate(t)
        a, b, d2 = search.pairs(position)
        tally.update(t, aux, a, b, d2, geometry.safe_distance_m, geometry.r_alpha_m)
        receiver, sender = _directed(a, b)
        if view is None:
            heard_aux = aux[sender]
        else:
            view.publish(step, aux)
            mask, heard_aux, _ = view.heard(step, receiver, sender)
            receiver = receiver[mask]
        out = control_step(
            position, heading, target, aux, desired, desired_dot,
            receiver, heard_aux, gains, geometry, law,
        )
        if recorder is not None and step % sample_every == 0:
            recorder.append(t, position, heading, aux, desired, out.turn_rate_rad_s)
        if step == steps:
            break
        target, aux = advance_auxiliary(target, aux, out, dt)
        position, heading = advance_unicycle(position, heading, gains.speed_m_s, out.turn_rate_rad_s, dt)
        if bar is not None and step % 500 == 0:
            bar.update(min(500, steps - bar.n))
    wall = time.perf_counter() - started
    if bar is not None:
        bar.update(steps - bar.n)
        bar.close()

    radio_stats = {}
    if view is not None:
        radio_stats = {"links_heard": view.heard_links, "links_stale": view.stale_links}
    run = None
    if recorder is not None:
        run = recorder.finish(
            wall_time_s=wall,
            separation_violations=tally.separation_violations,
            aux_violations=tally.aux_violations,
            min_vehicle_distance_m=tally.min_vehicle_m if np.isfinite(tally.min_vehicle_m) else None,
            min_vehicle_distance_time_s=tally.min_vehicle_t_s if np.isfinite(tally.min_vehicle_m) else None,
            min_aux_distance_m=tally.min_aux_m if np.isfinite(tally.min_aux_m) else None,
            extra={"radio": {**_radio_summary(radio, comm_range), **radio_stats}, "steps": steps},
        )
    return BatchResult(run, radio_stats)


def _radio_summary(radio: RadioParams, comm_range_m: float) -> dict:
    return {
        "range_m": comm_range_m, "loss_probability": radio.loss_probability,
        "latency_s": radio.latency_s, "jitter_s": radio.jitter_s, "seed": radio.seed,
    }


def _progress_bar(total: int, name: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{name} batch", unit="step", mininterval=0.5, leave=True)
