"""In-process N-aircraft simulator on swarm_agent.core.control: fixed step, deterministic.

``simulate`` flies one scenario (``sim_bridge.batch.engine.Swarms`` with one swarm) and records it:
every step is tallied for separation, a time series is sampled for the figures.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.batch.engine import BatchModel, Swarms
from sim_bridge.output.progress import Progress
from sim_bridge.output.recording import RunRecord, RunRecorder
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import Scenario
from swarm_agent.core.margins import MarginSettings

_PROGRESS_STEPS = 500  # steps flown between updates of the progress
COMPILING = "compiling the batch kernel (once: numba caches it)"


@dataclass
class BatchResult:
    record: RunRecord
    radio_stats: dict = field(default_factory=dict)


def batch_model(scenario: Scenario) -> BatchModel:
    """The scenario's ``[batch]`` table, validated (``ConfigError`` naming the field)."""
    return BatchModel.from_dict(dict(scenario.sections.get("batch", {})))


def margin_settings(scenario: Scenario) -> MarginSettings:
    """The scenario's ``[margins]`` table, validated."""
    return MarginSettings.from_dict(dict(scenario.sections.get("margins", {})))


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
    swarm = Swarms([scenario], [radio], dt, batch_model(scenario), margin_settings(scenario))
    gains = swarm.gains

    steps = int(round(duration / dt))
    sample_every = max(1, int(round(record_every_s / dt)))
    recorder = None
    if record:
        recorder = RunRecorder(
            scenario=scenario.name, mode="batch", step_s=dt, params=scenario.metrics_params(),
            ids=scenario.ids, r_b_m=gains.r_b_m, turn_rate_limit_rad_s=gains.turn_rate_limit_rad_s,
            n_samples=steps // sample_every + 1,
        )
    bar = Progress(steps, f"{scenario.name} batch", "step") if progress and steps > 0 else None
    on_sample = None if recorder is None else recorder.append
    started = time.perf_counter()
    with _compilation_shown(bar):
        while swarm.step_index < steps:
            flown = min(steps - swarm.step_index, _PROGRESS_STEPS if bar is not None else steps)
            swarm.fly(flown, sample_every, on_sample)
            if bar is not None:
                bar.update_to(swarm.step_index)
    desired, out = swarm.control()  # the last step is tallied, not flown
    if recorder is not None and steps % sample_every == 0:
        recorder.append(swarm.t_s, swarm.position, swarm.heading, swarm.aux, desired, out.turn_rate_rad_s)
    wall = time.perf_counter() - started
    if bar is not None:
        bar.close()

    view = swarm.view
    radio_stats = {} if view is None else {"links_heard": view.heard_links, "links_stale": view.stale_links}
    run = None
    if recorder is not None:
        tally = swarm.tally
        closest = float(tally.min_vehicle_m[0])
        aux_closest = float(tally.min_aux_m[0])
        run = recorder.finish(
            wall_time_s=wall,
            separation_violations=int(tally.separation_violations[0]),
            aux_violations=int(tally.aux_violations[0]),
            min_vehicle_distance_m=closest if np.isfinite(closest) else None,
            min_vehicle_distance_time_s=float(tally.min_vehicle_t_s[0]) if np.isfinite(closest) else None,
            min_aux_distance_m=aux_closest if np.isfinite(aux_closest) else None,
            extra={"radio": {**_radio_summary(radio, swarm.comm_range_m), **radio_stats}, "steps": steps},
        )
    return BatchResult(run, radio_stats)


def _compilation_shown(bar: Progress | None):
    """While flying: the progress paused, saying so, while numba compiles the kernel
    (``kernel.compilation_reported``), its time left estimated from the flying after."""
    if bar is None:
        return contextlib.nullcontext()
    from sim_bridge.batch import kernel

    return kernel.compilation_reported(lambda: bar.pause(COMPILING), bar.resume)


def _radio_summary(radio: RadioParams, comm_range_m: float) -> dict:
    return {
        "range_m": comm_range_m, "loss_probability": radio.loss_probability,
        "latency_s": radio.latency_s, "jitter_s": radio.jitter_s, "seed": radio.seed,
    }

