"""The compiled kernel flies as the NumPy engine does (``sim_bridge/batch/kernel.py``).

Not bit-exact: numba calls libm's atan2 where NumPy's arctan2 loop has its own vectorised one,
and numba cubes r_phi by multiplication where NumPy calls its power loop; the two differ in the
last bit now and then (about 1e-15 rad, m). The auxiliaries do not depend on the aircraft's
positions and stay the same; an aircraft carries such a difference along without growing it,
except while it weaves about an auxiliary slower than itself, well inside r_phi, where the
heading loop is chaotic and the difference grows tenfold in about 6 s (config/campaign/dense.toml,
seed 3, encounter 5, from about 90 s). The tolerance is 1e-9 m (and 1e-9 rad, m/s, s); the
flights below have no such weave.
"""

from __future__ import annotations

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
         "last_off_track_s", "last_avoiding_s", "tracks_close_s")
COUNTS = ("separation_violations", "aux_violations")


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


def test_what_the_kernel_does_not_model_is_flown_by_the_numpy_engine():
    lossy = Swarms([_paper8()], [RadioParams(loss_probability=0.1)], 0.01)
    delayed = Swarms([_paper8()], [RadioParams()], 0.01, BatchModel(turn_delay_s=0.05))
    assert not kernel.covers(lossy) and not kernel.covers(delayed)
    lossy.fly(20)
    assert lossy.step_index == 20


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
