"""A sample of every shipped campaign spec flown whole on both batch engines, as JSON on stdout:
per spec, the largest difference of the flights and of the encounters' figures, and what of the
radio the sample exercised. Run by tests/sim_bridge/batch/test_kernel.py in a process of its own.

    python -m tests.sim_bridge.batch.side_by_side
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, replace

import numpy as np

from sim_bridge.batch.engine import Swarms
from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.runner import outcomes
from sim_bridge.campaign.spec import load_spec
from tests.conftest import CONFIG

ENCOUNTERS = 4
# paper_types with every degradation the kernel flies at once
EVERY_DEGRADATION = ["radio.loss_probability=0.1", "radio.latency_s=0.05", "radio.jitter_s=0.05",
                     "radio.range_m=35.0", "batch.publish_rate_hz=10.0", "batch.turn_lag_s=0.2",
                     "batch.turn_delay_s=0.1", "batch.wind_speed_m_s=0.2", "batch.wind_from_deg=250.0",
                     "batch.wind_turbulence_m_s=0.1", "encounters.silent_probability=1.0"]
FIRST = range(ENCOUNTERS)
SAMPLES = {path.stem: (path, [], FIRST) for path in sorted((CONFIG / "campaign").glob("*.toml"))
           if path.stem != "intruders"}
SAMPLES["paper_types_every_degradation"] = (CONFIG / "campaign" / "paper_types.toml", EVERY_DEGRADATION, FIRST)
# encounters whose conflicts close and reopen: two or three each by 300 s
SAMPLES["paper_types_reopening"] = (CONFIG / "campaign" / "paper_types.toml", ["campaign.duration_s=300"],
                                    (22, 33, 43, 46))


def _largest_difference(a, b) -> float:
    """The largest |a - b| of two outcomes' figures; inf where they differ otherwise."""
    worst = 0.0
    for x, y in zip(asdict(a).values(), asdict(b).values()):
        if isinstance(x, float) and isinstance(y, float):
            worst = max(worst, abs(x - y))
        elif x != y:
            return math.inf
    return worst


def side_by_side(path, overrides, indices) -> dict:
    spec = load_spec(path, overrides)
    encounters = [draw_encounter(spec, 0, i) for i in indices]
    radios = [replace(spec.radio, seed=e.raw["radio"]["seed"]) for e in encounters]
    steps = int(round(spec.campaign.duration_s / spec.step_s))
    flown = []
    for compiled in (False, True):
        swarms = Swarms([e.scenario for e in encounters], radios, spec.step_s, spec.batch, spec.margins, compiled)
        swarms.fly(steps)
        swarms.control()
        flown.append((swarms, outcomes(swarms, encounters, steps * spec.step_s, spec.deadlock_open_s)))
    (reference, ours), (compiled, theirs) = flown
    view = compiled.view
    return {
        "flight_m": max(float(np.abs(getattr(reference, name) - getattr(compiled, name)).max())
                        for name in ("position", "aux", "target")),
        "figures": max(_largest_difference(a, b) for a, b in zip(ours, theirs)),
        "links": None if view is None else [view.heard_links, view.stale_links, view.ghost_links],
        "reference_links": None if reference.view is None else [reference.view.heard_links, reference.view.stale_links,
                                                                reference.view.ghost_links],
        "silent": int(compiled.silent.sum()),
        "avoided": bool(reference.tally.last_avoiding_s.max() > 0),
        "most_conflicts": int(reference.tally.conflicts.max()),
    }


if __name__ == "__main__":
    print(json.dumps({name: side_by_side(*sample) for name, sample in SAMPLES.items()}))
