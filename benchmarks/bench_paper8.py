"""Wall time of paper8: 600 s at dt = 0.01 s, as `swarm-sim batch` runs it.

    taskset -c 0 .venv/bin/python -m benchmarks.bench_paper8
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from sim_bridge.batch.simulate import simulate
from sim_bridge.output.run_files import write_run_output
from swarm_agent.config.scenario import load_scenario

CONFIG = Path(__file__).resolve().parent.parent / "config" / "paper8.toml"


def main() -> None:
    scenario = load_scenario(CONFIG)
    started = time.perf_counter()
    result = simulate(scenario)
    simulated = time.perf_counter() - started
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        write_run_output(result.record, out)
        written = time.perf_counter() - t0
    steps = int(round(scenario.duration_s / scenario.step_s))
    print(f"paper8: {steps} steps of {scenario.step_s} s, {len(scenario.vehicles)} aircraft")
    print(f"  simulation {simulated:.2f} s ({simulated / steps * 1e6:.1f} us/step, "
          f"x{scenario.duration_s / simulated:.0f} real time)")
    print(f"  metrics, CSV and three PNGs {written:.2f} s; total {simulated + written:.2f} s")


if __name__ == "__main__":
    main()
