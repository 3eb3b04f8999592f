"""The compiled kernel flies as the NumPy engine does (``sim_bridge/batch/kernel.py``).

The two call the same functions, but numba calls libm's atan2, atan, exp and log1p where NumPy
may run SIMD loops of its own (AVX-512 here) that differ in the last bit now and then (about
1e-15 rad, m). An aircraft carries such a difference along without growing it, except while it
weaves about an auxiliary slower than itself, well inside r_phi, where the heading loop is
chaotic and the difference grows tenfold in a few seconds (config/campaign/dense.toml, seed 3,
encounter 5, from about 90 s). So the flights flown in this process are compared to 1e-9 m (and
1e-9 rad, m/s, s) over stretches with no such weave, and a sample of every shipped spec is flown
whole in a process whose NumPy calls libm, where the two agree bit for bit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.batch import kernel
from sim_bridge.batch.engine import BatchModel, Swarms
from sim_bridge.batch.simulate import COMPILING
from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.spec import load_spec
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.margins import MarginSettings
from tests.conftest import CONFIG, ROOT

TOLERANCE = 1e-9
STATE = ("position", "heading", "aux", "target", "turn_rate")
TALLY = ("min_vehicle_m", "min_vehicle_t_s", "min_aux_m", "max_aux_offset_m", "peak_tracking_error_m",
         "last_off_track_s", "last_avoiding_s", "conflict_since_s", "tracks_close_s")
COUNTS = ("separation_violations", "aux_violations", "conflicts")


def _both(scenarios, radios, dt_s, model=BatchModel(), margin=MarginSettings()):
    return [Swarms(scenarios, radios, dt_s, model, margin, compiled=compiled) for compiled in (False, True)]


def _fly_both(engines, steps, sample_every=0):
    samples = []
    for swarms in engines:
        flown = []
        swarms.fly(steps, sample_every, lambda *sample: flown.append([np.array(x) for x in sample]))
        samples.append(flown)
    return samples


def _assert_same_flight(reference, compiled):
    assert compiled.step_index == reference.step_index
    for name in STATE:
        np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name), rtol=0, atol=TOLERANCE,
                                   err_msg=name)
    for name in TALLY:
        np.testing.assert_allclose(getattr(compiled.tally, name), getattr(reference.tally, name), rtol=0,
                                   atol=TOLERANCE, err_msg=name)
    for name in COUNTS:
        np.testing.assert_array_equal(getattr(compiled.tally, name), getattr(reference.tally, name), err_msg=name)


# Table I's types with auxiliaries slower than their aircraft and a heading gain the lag allows
# (docs/controller.md section 10), in a range that leaves the margins a band
WITH_MARGIN_ROOM = ["swarm.comm_range_m=150.0", "swarm.R_alpha_m=120.0", "swarm.h_alpha_m=90.0",
                    "vehicle_types.slow.kappa_alpha_m_s=0.05", "vehicle_types.slow.k_heading_rad_s=0.9",
                    "vehicle_types.fast.kappa_alpha_m_s=0.03", "vehicle_types.fast.kappa_o_m_s=0.03",
                    "vehicle_types.fast.k_heading_rad_s=0.9"]


def _paper8(law: str = "eq23"):
    return replace(load_scenario(CONFIG / "paper8.toml"), law=law)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["eq23", "eq9", "budget"])
def test_paper8_flown_compiled_matches_the_numpy_engine_through_the_crossing(law):
    scenario = _paper8(law)
    engines = _both([scenario], [RadioParams()], 0.02)
    assert kernel.covers(engines[1])
    _fly_both(engines, 6000)  # 120 s: every aircraft through the crossing at the origin
    _assert_same_flight(*engines)
    assert engines[0].tally.last_avoiding_s.max() > 0  # the conflict was there to resolve


def test_the_standoff_law_flown_compiled_matches_the_numpy_engine():
    engines = _both([replace(_paper8(), heading_law="standoff")], [RadioParams()], 0.02)
    assert kernel.covers(engines[1])
    _fly_both(engines, 3000)  # 60 s: every aircraft inside r_phi of its auxiliary, circling it
    _assert_same_flight(*engines)


def test_the_samples_flown_compiled_are_the_numpy_engines():
    engines = _both([_paper8()], [RadioParams()], 0.01)
    reference, compiled = _fly_both(engines, 1203, sample_every=10)
    assert len(compiled) == len(reference) == 121
    for ours, theirs in zip(compiled, reference):
        for x, y in zip(ours, theirs):
            np.testing.assert_allclose(x, y, rtol=0, atol=TOLERANCE)


@pytest.mark.slow
def test_a_lagging_turn_with_margins_applied_is_flown_compiled_as_in_numpy():
    model = BatchModel(turn_lag_s=0.3, substeps=3)
    wide = load_scenario(CONFIG / "paper8.toml", WITH_MARGIN_ROOM)
    engines = _both([wide], [RadioParams()], 0.02, model, MarginSettings(apply=True))
    assert kernel.covers(engines[1])
    _fly_both(engines, 5000)
    _assert_same_flight(*engines)


@pytest.mark.slow
@pytest.mark.parametrize(("law", "heading_law"), [("eq23", "eq15"), ("budget", "eq15"), ("eq23", "standoff")])
def test_campaign_encounters_flown_together_compiled_match_the_numpy_engine(law, heading_law):
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml",
                     [f'campaign.law="{law}"', f'campaign.heading_law="{heading_law}"'])
    encounters = [draw_encounter(spec, 3, i) for i in range(8)]
    radios = [replace(spec.radio, seed=e.raw["radio"]["seed"]) for e in encounters]
    engines = _both([e.scenario for e in encounters], radios, spec.step_s, spec.batch, spec.margins)
    assert kernel.covers(engines[1])
    _fly_both(engines, 3000)
    _assert_same_flight(*engines)
    assert engines[0].tally.last_avoiding_s.max() > 0


def test_a_swarm_too_large_for_every_pair_is_flown_on_the_k_d_tree_candidates_as_in_numpy():
    from benchmarks.swarms import dense_swarm

    scenario = dense_swarm(60, duration_s=20.0)
    engines = _both([scenario], [RadioParams()], 0.01)
    _fly_both(engines, 800)  # several candidate rebuilds
    _assert_same_flight(*engines)
    assert engines[1].search.builds >= 2


# Every degradation of the paper's model the kernel flies, each alone, on paper8 through its crossing
DEGRADATIONS = {
    "lossy_late_jittery_radio_at_10_hz": (RadioParams(loss_probability=0.2, latency_s=0.05, jitter_s=0.05),
                                          BatchModel(publish_rate_hz=10.0)),
    "radio_range_short_of_R": (RadioParams(range_m=30.0), BatchModel()),
    "turn_dead_time_behind_a_lagging_turn": (RadioParams(), BatchModel(turn_delay_s=0.1, turn_lag_s=0.2)),
    "steady_wind": (RadioParams(), BatchModel(wind_speed_m_s=0.3, wind_from_deg=200.0)),
    "gusts": (RadioParams(seed=4), BatchModel(wind_turbulence_m_s=0.3)),
}


@pytest.mark.parametrize("name", DEGRADATIONS)
def test_each_degradation_is_flown_compiled_as_in_numpy(name):
    radio, model = DEGRADATIONS[name]
    engines = _both([_paper8()], [radio], 0.02, model)
    assert kernel.covers(engines[1])
    _fly_both(engines, 3000)  # 60 s: into the crossing
    _assert_same_flight(*engines)
    _assert_same_view(*engines)


def test_agents_falling_silent_are_flown_compiled_as_in_numpy_and_kept_as_ghosts():
    silent = load_scenario(CONFIG / "paper8.toml", ["silence.ids=[2, 5]", "silence.after_s=10.0"])
    engines = _both([silent], [RadioParams(latency_s=0.04)], 0.02, BatchModel(peer_stale_after_s=0.5))
    _fly_both(engines, 3000)
    _assert_same_flight(*engines)
    _assert_same_view(*engines)
    np.testing.assert_array_equal(engines[1].silent, engines[0].silent)
    np.testing.assert_allclose(engines[1].loiter_point, engines[0].loiter_point, rtol=0, atol=TOLERANCE)
    assert engines[1].silent.sum() == 2 and engines[1].view.ghost_links > 0


def _assert_same_view(reference, compiled):
    if reference.view is None:
        return
    for name in ("stale_links", "heard_links", "ghost_links"):
        assert getattr(compiled.view, name) == getattr(reference.view, name), name
    assert reference.view.heard_links > 0


def _numpy_calling_libm() -> dict:
    """An environment in which NumPy's math loops call libm, as numba does: its SIMD loops of
    atan2, atan, exp and log1p (AVX-512 here) round differently in the last bit."""
    from numpy._core import _multiarray_umath as umath

    found = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]
    return {**os.environ, "NPY_DISABLE_CPU_FEATURES": " ".join(found)}


@pytest.mark.slow  # 60-100 s: four encounters of every spec, whole, on each engine
def test_a_sample_of_every_shipped_spec_flies_whole_on_the_kernel_as_on_the_numpy_engine():
    done = subprocess.run([sys.executable, "-m", "tests.sim_bridge.batch.side_by_side"], cwd=ROOT,
                          env=_numpy_calling_libm(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    flown = json.loads(done.stdout)
    for name, sample in flown.items():
        assert sample["flight_m"] <= TOLERANCE and sample["figures"] <= TOLERANCE, (name, sample)
        assert sample["links"] == sample["reference_links"] and sample["avoided"], (name, sample)
    lossy, every = flown["fixedwing"], flown["paper_types_every_degradation"]
    assert lossy["links"][0] > 0 and every["links"][2] > 0 and every["silent"] > 0
    assert flown["paper_types_reopening"]["most_conflicts"] >= 2


def test_intruders_are_flown_by_the_numpy_engine():
    intruders = Swarms([load_scenario(CONFIG / "intruder_crossing4.toml")], [RadioParams()], 0.05)
    assert not kernel.covers(intruders)
    intruders.fly(20)
    assert intruders.step_index == 20


@pytest.mark.slow  # compiles the kernel afresh: 20-25 s
def test_a_batch_run_says_once_that_it_compiles_the_kernel_and_the_next_loads_it_from_the_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}  # empty: the kernel is compiled

    def progress_lines(out: str) -> list[str]:
        done = subprocess.run(
            [sys.executable, "-m", "sim_bridge.cli", "batch", "config/paper8.toml", "--out", str(tmp_path / out),
             "--duration", "20", "--no-plots"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return [line for line in done.stderr.splitlines() if line.startswith("paper8 batch:")]

    first = progress_lines("first")
    assert first[0] == f"paper8 batch: 0/2000 step (0 %), {COMPILING}"
    assert [COMPILING in line for line in first].count(True) == 1
    assert first[-1].startswith("paper8 batch: 2000/2000 step (100 %), done in")
    second = progress_lines("second")
    assert not [line for line in second if COMPILING in line]
    assert second[-1].startswith("paper8 batch: 2000/2000 step (100 %), done in")
