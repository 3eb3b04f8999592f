"""Batch throughput against RVO2/ORCA's C++ core, same N, density and neighbour range.

    OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python -m benchmarks.bench_throughput

Both simulators get the same aircraft (Table I's slower type on a jittered 34 m grid, about
four neighbours within R = 40 m each, so density is the same at every N), the same step
(0.01 s) and the same neighbour range. RVO2 gets radius r/2 = 2 m, max speed v = 1.5 m/s,
at most 10 neighbours and a 10 s horizon (its examples' values) and each step a preferred
velocity toward the aircraft's desired point, as a user of pyrvo would set it.

Two RVO2 figures are printed: its C++ ``do_step`` alone, and the whole step as driven from
Python (preferred velocities in, positions out, one call per agent: pyrvo has no array API).
Ours is the whole step of ``sim_bridge.batch.simulate`` as it flies an ideal radio, on the compiled
kernel (``sim_bridge.batch.kernel``): desired tracks, neighbour search, controller for every aircraft,
integration and the step-exact safety tally. The kernel's first call in a process is timed
apart: with an empty numba cache (its compilation) and with the cache written (loading it).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks.swarms import COMM_RANGE_M, SAFE_DISTANCE_M, TABLE_I_SLOW, dense_swarm
from sim_bridge.batch.simulate import simulate
from swarm_agent.config.scenario import initial_state

DT_S = 0.01


def steps_for(n: int) -> int:
    return max(20, min(2000, int(2_000_000 / n)))


def ours(n: int) -> float:
    """Seconds per step."""
    steps = steps_for(n)
    scenario = dense_swarm(n, duration_s=steps * DT_S, dt_s=DT_S)
    simulate(scenario, duration_s=5 * DT_S, record=False)  # warm-up
    started = time.perf_counter()
    simulate(scenario, record=False)
    return (time.perf_counter() - started) / (steps + 1)


_FIRST_CALL = """
import time
started = time.perf_counter()
from benchmarks.swarms import dense_swarm
from sim_bridge.batch.simulate import simulate
simulate(dense_swarm(8), duration_s=0.05, record=False)
print(time.perf_counter() - started)
"""


def first_call_s() -> tuple[float, float]:
    """Seconds to the end of the first ``simulate`` in a new process: (empty numba cache, cache written)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = [subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True,
                               check=True) for _ in range(2)]
    return float(runs[0].stdout), float(runs[1].stdout)


def rvo2(n: int) -> tuple[float, float]:
    """(seconds per do_step, seconds per whole Python-driven step)."""
    import pyrvo

    scenario = dense_swarm(n, dt_s=DT_S)
    state = initial_state(scenario)
    tracks = scenario.tracks()
    sim = pyrvo.RVOSimulator(
        DT_S, COMM_RANGE_M, 10, 10.0, 10.0, SAFE_DISTANCE_M / 2, TABLE_I_SLOW["speed_m_s"]
    )
    for x, y in state.position_m:
        sim.add_agent((float(x), float(y)))
    steps = steps_for(n)
    core = 0.0
    started = time.perf_counter()
    for step in range(steps):
        goal, _ = tracks.evaluate(step * DT_S)
        position = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)])
        to_goal = goal - position
        dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
        pref = to_goal * (np.minimum(dist, TABLE_I_SLOW["speed_m_s"]) / np.maximum(dist, 1e-9))[:, None]
        for i in range(n):
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        t0 = time.perf_counter()
        sim.do_step()
        core += time.perf_counter() - t0
    whole = time.perf_counter() - started
    return core / steps, whole / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 100, 1000, 10000])
    parser.add_argument("--no-rvo2", action="store_true")
    args = parser.parse_args()
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 (and taskset -c 0) to hold RVO2 to one core as well")
    compiling, loading = first_call_s()
    print(f"first simulate in a process: {compiling:.1f} s with an empty numba cache, {loading:.2f} s with it written")
    print(f"{'N':>6} {'ours us/step':>13} {'ours ac-steps/s':>16} {'us/ac-step':>11} "
          f"{'RVO2 core us/step':>18} {'x core':>7} {'RVO2+py us/step':>16} {'x whole':>8}")
    per_aircraft = {}
    for n in args.sizes:
        t_ours = ours(n)
        per_aircraft[n] = t_ours / n
        row = f"{n:>6} {t_ours * 1e6:>13.1f} {n / t_ours:>16,.0f} {t_ours / n * 1e6:>11.3f}"
        if not args.no_rvo2:
            core, whole = rvo2(n)
            row += f" {core * 1e6:>18.1f} {core / t_ours:>6.2f}x {whole * 1e6:>16.1f} {whole / t_ours:>7.2f}x"
        print(row, flush=True)
    if 100 in per_aircraft and 10000 in per_aircraft:
        print(f"cost per aircraft-step, N=10000 / N=100: {per_aircraft[10000] / per_aircraft[100]:.2f}x")


if __name__ == "__main__":
    main()
