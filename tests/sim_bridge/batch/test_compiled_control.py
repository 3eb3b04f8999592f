"""The simulated agents' controller on the kernel's compiled laws (``sim_bridge/batch/compiled_control.py``):
what ``control_step`` computes, for any rows and links."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.batch.compiled_control import (
    LoadingController,
    compiled_control_rows,
    compiled_control_step,
    load,
)
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core import intruders as intruder_rule
from swarm_agent.core.control import TRACKING_LAWS, control_step
from swarm_agent.core.params import HEADING_LAWS
from tests.conftest import CONFIG

SCENARIO = load_scenario(CONFIG / "paper8.toml")
load(SCENARIO.gains(), SCENARIO.geometry)
TOLERANCE = 1e-9  # NumPy's vector loops and libm may round atan2 and exp apart in the last bit

coordinate = st.floats(-60.0, 60.0)


@st.composite
def rows_and_links(draw):
    n = draw(st.integers(1, 4))
    m = draw(st.integers(0, 8))
    pairs = st.lists(st.tuples(coordinate, coordinate), min_size=n, max_size=n)
    position, target, aux, desired = (np.array(draw(pairs)) for _ in range(4))
    desired_dot = np.array(draw(st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=n, max_size=n)))
    course = np.array(draw(st.lists(st.floats(-3.2, 3.2), min_size=n, max_size=n)))
    ground_speed = np.array(draw(st.lists(st.floats(0.5, 3.0), min_size=n, max_size=n)))
    receiver = np.array(draw(st.lists(st.integers(0, n - 1), min_size=m, max_size=m)), dtype=np.intp)
    # neighbours near their receiver's auxiliary, so that many links lie inside h^alpha
    offsets = np.array(draw(st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=m, max_size=m)))
    neighbour_aux = aux[receiver] + offsets.reshape(-1, 2)
    types = draw(st.lists(st.integers(0, len(SCENARIO.vehicles) - 1), min_size=n, max_size=n))
    return position, course, target, aux, desired, desired_dot, receiver, neighbour_aux, types, ground_speed


def _assert_same(ours, reference) -> None:
    for name in ("turn_rate_rad_s", "target_velocity", "aux_velocity"):
        np.testing.assert_allclose(getattr(ours, name), getattr(reference, name), rtol=0, atol=TOLERANCE,
                                   err_msg=name)
    for name in ("unsaturated_turn_rate_rad_s", "aux_heading_rad", "heading_error_rad"):
        np.testing.assert_allclose(getattr(ours.heading, name), getattr(reference.heading, name), rtol=0,
                                   atol=TOLERANCE, err_msg=name)
    np.testing.assert_array_equal(ours.avoiding, reference.avoiding)


@settings(max_examples=300, deadline=None)
@given(rows_and_links(), st.sampled_from(TRACKING_LAWS), st.sampled_from(HEADING_LAWS))
def test_the_compiled_controller_computes_what_control_step_does(drawn, law, heading_law):
    position, course, target, aux, desired, desired_dot, receiver, neighbour_aux, types, ground_speed = drawn
    args = (position, course, target, aux, desired, desired_dot, receiver, neighbour_aux,
            SCENARIO.gains().take(types), SCENARIO.geometry, law, ground_speed, heading_law)
    _assert_same(compiled_control_step(*args), control_step(*args))


@st.composite
def agents_rows(draw, law: str, heading_law: str):
    """The calls of 1-6 agents, one row each with its own neighbours and type, as ``Agent`` makes them."""
    rows = []
    for _ in range(draw(st.integers(1, 6))):
        position, course, target, aux, desired, desired_dot, _, _, types, ground_speed = draw(rows_and_links())
        m = draw(st.integers(0, 5))
        offsets = np.array(draw(st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=m, max_size=m)))
        rows.append((position[:1], course[:1], target[:1], aux[:1], desired[:1], desired_dot[:1],
                     np.zeros(m, dtype=np.intp), aux[:1] + offsets.reshape(-1, 2), SCENARIO.gains().take(types[:1]),
                     SCENARIO.geometry, law, ground_speed[:1], heading_law, None))
    return rows


@settings(max_examples=200, deadline=None)
@given(st.data(), st.sampled_from(TRACKING_LAWS), st.sampled_from(HEADING_LAWS))
def test_the_agents_of_a_process_stepped_as_one_batch_get_what_each_would_alone(data, law, heading_law):
    rows = data.draw(agents_rows(law, heading_law))
    for ours, row in zip(compiled_control_rows(rows), rows, strict=True):
        _assert_same(ours, control_step(*row))


def test_in_a_batch_an_agent_with_intruders_to_avoid_runs_alone_and_the_others_together():
    one = np.array([[0.0, 0.0]])
    links = intruder_rule.links([0], [[3.0, 0.0]], [[-1.0, 0.0]], [True], [5.0], [9.0], 0.5)
    plain = (one + 40.0, np.zeros(1), one + 40.0, one + 40.0, one + 60.0, one, np.zeros(1, dtype=np.intp),
             one + 45.0, SCENARIO.gains().take([1]), SCENARIO.geometry, "eq23", np.ones(1), "eq15", None)
    avoiding = (one, np.zeros(1), one, one, one + 20.0, one, np.zeros(0, dtype=np.intp), np.zeros((0, 2)),
                SCENARIO.gains().take([0]), SCENARIO.geometry, "eq23", np.ones(1), "eq15", links)
    rows = [plain, avoiding, plain]
    outputs = compiled_control_rows(rows)
    for ours, row in zip(outputs, rows, strict=True):
        _assert_same(ours, control_step(*row))
    assert outputs[1].sidestep is not None


def test_a_tick_with_intruders_to_avoid_runs_control_step_itself():
    one = np.array([[0.0, 0.0]])
    links = intruder_rule.links([0], [[3.0, 0.0]], [[-1.0, 0.0]], [True], [5.0], [9.0], 0.5)
    args = (one, np.zeros(1), one, one, one + 20.0, one, np.zeros(0, dtype=np.intp), np.zeros((0, 2)),
            SCENARIO.gains().take([0]), SCENARIO.geometry, "eq23", np.ones(1), "eq15", links)
    ours, reference = compiled_control_step(*args), control_step(*args)
    np.testing.assert_array_equal(ours.aux_velocity, reference.aux_velocity)
    assert ours.sidestep is not None


@pytest.mark.parametrize("law, heading_law", [("eq99", "eq15"), ("eq23", "eq16")])
def test_an_unknown_law_is_refused_as_control_step_refuses_it(law, heading_law):
    one = np.array([[0.0, 0.0]])
    with pytest.raises(ValueError, match="law must be one of"):
        compiled_control_step(one, np.zeros(1), one, one, one, one, np.zeros(0, dtype=np.intp), np.zeros((0, 2)),
                              SCENARIO.gains().take([0]), SCENARIO.geometry, law, np.ones(1), heading_law)


def test_hosted_agents_fly_the_compiled_laws_once_they_are_loaded():
    steps = LoadingController(SCENARIO.gains(), SCENARIO.geometry)
    assert steps.step is control_step
    steps.start()
    assert steps.loaded.wait(120.0)
    one = np.array([[0.0, 0.0]])
    args = (one, np.zeros(1), one, one, one + 20.0, one, np.zeros(0, dtype=np.intp), np.zeros((0, 2)),
            SCENARIO.gains().take([0]), SCENARIO.geometry, "eq23", np.ones(1), "eq15")
    np.testing.assert_allclose(steps(*args).turn_rate_rad_s, control_step(*args).turn_rate_rad_s, atol=TOLERANCE)
    assert steps.step is compiled_control_step


def test_what_loading_the_compiled_laws_made_is_kept_out_of_the_collectors_full_passes():
    steps = LoadingController(SCENARIO.gains(), SCENARIO.geometry)
    steps.start()
    assert steps.loaded.wait(120.0)
    tracked = [o for o in gc.get_objects() if type(o).__module__.startswith(("numba", "llvmlite"))]
    assert not tracked, tracked[:5]


def test_an_agents_calls_take_the_laws_as_loaded_without_compiling_them_again():
    from sim_bridge.batch import kernel

    readonly = SCENARIO.gains()  # an agent's gains are read-only; its positions are not
    strided = np.zeros((3, 4))[:, ::2]
    compiled_control_step(np.zeros((1, 2)), np.zeros(1), np.ones((1, 2)), np.ones((1, 2)), strided[:1],
                          np.zeros((1, 2)), np.zeros(3, dtype=np.int32), strided, readonly, SCENARIO.geometry,
                          "budget", np.ones(1), "standoff")
    assert len(kernel.control_rows.signatures) == 1

