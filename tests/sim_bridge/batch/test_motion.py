"""How the batch simulator's aircraft move over a step (``sim_bridge/batch/motion.py``)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.batch.motion import SERIES_HALF_TURN_RAD, half_turn_cos_sinc, lagged_arcs, unicycle_arc

within = st.floats(-SERIES_HALF_TURN_RAD, SERIES_HALF_TURN_RAD)


@given(within)
def test_within_its_range_the_half_turn_series_is_libm_to_an_ulp_or_two(t):
    cos, sinc = half_turn_cos_sinc(np.array([t]))
    exact_sinc = 1.0 if t == 0.0 else math.sin(t) / t
    assert abs(cos[0] - math.cos(t)) <= 2.3e-16 and abs(sinc[0] - exact_sinc) <= 2.3e-16


@given(st.floats(SERIES_HALF_TURN_RAD, 3.0).filter(lambda t: t > SERIES_HALF_TURN_RAD), st.sampled_from([1.0, -1.0]))
def test_beyond_its_range_the_half_turn_is_libms(t, sign):
    cos, sinc = half_turn_cos_sinc(np.array([sign * t, 0.01]))
    assert cos[0] == np.cos(sign * t) and sinc[0] == np.sin(sign * t) / (sign * t)


@given(st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi), st.integers(1, 6))
def test_a_lagging_turn_already_at_its_command_flies_the_held_arc(rate, heading, substeps):
    x, y, h, flown = lagged_arcs(np.zeros(1), np.zeros(1), np.array([heading]), np.array([rate]), np.array([rate]),
                                 np.array([20.0]), 0.05, 0.3, substeps)
    held = unicycle_arc(np.zeros(1), np.zeros(1), np.array([heading]), np.array([20.0]), np.array([rate]), 0.05)
    np.testing.assert_allclose([x[0], y[0]], [held[0][0], held[1][0]], rtol=0, atol=1e-12)
    assert abs(math.remainder(h[0] - held[2][0], 2 * math.pi)) <= 1e-12 and flown[0] == rate
