"""In-process N-aircraft simulator on swarm_agent.control: fixed step, deterministic.

Each step: desired tracks -> neighbour links (k-d tree on the true positions, range R) ->
radio (loss, delay) -> controller for all rows at once -> integrate. The vehicles follow eq. 1
exactly over a step with the commanded (zero-order-held) turn rate; the controller's own
states z^o, z^alpha are integrated by forward Euler, as the agent daemon does at its ticks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sim_bridge.radio import DelayedNeighbourView, LinkModel, RadioParams
from sim_bridge.recorder import RunRecord, RunRecorder
from swarm_agent.control import control_step, wrap_angle_rad
from swarm_agent.scenario import Scenario, initial_state

_OMEGA_EPS = 1e-9


def advance_unicycle(position, heading_rad, speed_m_s, turn_rate_rad_s, dt_s):
    """Exact solution of eq. 1 over dt for a constant turn rate (arcs, or lines when omega = 0)."""
    phi_next = heading_rad + turn_rate_rad_s * dt_s
    turning = np.abs(turn_rate_rad_s) > _OMEGA_EPS
    safe_w = np.where(turning, turn_rate_rad_s, 1.0)
    dx = np.where(
        turning,
        speed_m_s / safe_w * (np.sin(phi_next) - np.sin(heading_rad)),
        speed_m_s * dt_s * np.cos(heading_rad),
    )
    dy = np.where(
        turning,
        -speed_m_s / safe_w * (np.cos(phi_next) - np.cos(heading_rad)),
        speed_m_s * dt_s * np.sin(heading_rad),
    )
    return position + np.stack((dx, dy), axis=1), wrap_angle_rad(phi_next)


def neighbour_links(position: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Directed links (receiver, sender) for every pair within range: O(N log N)."""
    pairs = cKDTree(position).query_pairs(range_m, output_type="ndarray")
    if pairs.size == 0:
        empty = np.empty(0, dtype=np.intp)
        return empty, empty
    return np.concatenate((pairs[:, 0], pairs[:, 1])), np.concatenate((pairs[:, 1], pairs[:, 0]))


@dataclass
class SafetyTally:
    """Step-exact separation figures, over every integration step (not only samples)."""

    min_vehicle_m: float = np.inf
    min_vehicle_t_s: float = 0.0
    min_aux_m: float = np.inf
    separation_violations: int = 0
    aux_violations: int = 0

    def update(self, t_s, position, aux, receiver, sender, r_m, r_alpha_m):
        if receiver.size == 0:
            return
        half = receiver.size // 2  # links come in both directions; look at each pair once
        a, b = receiver[:half], sender[:half]
        d_vehicle = np.hypot(*(position[a] - position[b]).T)
        d_aux = np.hypot(*(aux[a] - aux[b]).T)
        k = int(np.argmin(d_vehicle))
        if d_vehicle[k] < self.min_vehicle_m:
            self.min_vehicle_m, self.min_vehicle_t_s = float(d_vehicle[k]), float(t_s)
        self.min_aux_m = min(self.min_aux_m, float(d_aux.min()))
        self.separation_violations += bool(d_vehicle[k] < r_m)
        self.aux_violations += bool(d_aux.min() < r_alpha_m)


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
    for step in range(steps + 1):
        t = step * dt
        desired, desired_dot = tracks.evaluate(t)
        receiver, sender = neighbour_links(position, comm_range)
        tally.update(t, position, aux, receiver, sender, geometry.safe_distance_m, geometry.r_alpha_m)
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
        target = target + out.target_velocity * dt
        aux = aux + out.aux_velocity * dt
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
