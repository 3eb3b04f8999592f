"""RunRecorder and RunRecord: the samples of a run in memory."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.output.metrics import compute_metrics
from sim_bridge.output.recording import RunRecorder
from tests.sim_bridge.records import head_on


@pytest.mark.parametrize("n_samples", [None, 3, 1000])
def test_recorder_builds_the_record_it_was_fed(n_samples):
    ref = head_on()
    rec = RunRecorder(
        scenario=ref.scenario, mode=ref.mode, step_s=ref.step_s, params=ref.params,
        ids=ref.ids, r_b_m=ref.r_b_m, turn_rate_limit_rad_s=ref.turn_rate_limit_rad_s,
        n_samples=n_samples,
    )
    for k in range(ref.n_samples):
        rec.append(
            ref.t_s[k], ref.position_m[k], ref.heading_rad[k], ref.aux_position_m[k],
            ref.desired_position_m[k], ref.turn_rate_rad_s[k],
        )
    assert len(rec) == ref.n_samples
    out = rec.finish(wall_time_s=4.0, separation_violations=2, extra={"x": 1})
    for name in ("t_s", "position_m", "heading_rad", "aux_position_m",
                 "desired_position_m", "turn_rate_rad_s", "ids", "r_b_m"):
        np.testing.assert_array_equal(getattr(out, name), getattr(ref, name))
    assert out.separation_violations == 2 and out.extra == {"x": 1}
    assert compute_metrics(out)["conflicts"] == compute_metrics(ref)["conflicts"]


def test_record_rejects_wrong_shapes_and_modes():
    with pytest.raises(ValueError):
        head_on(heading_rad=np.zeros((3, 2)))
    with pytest.raises(ValueError):
        head_on(mode="sitl")

