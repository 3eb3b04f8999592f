"""Controller cost per aircraft-step, as the agent daemon calls it (one row, M neighbours).

    taskset -c 0 .venv/bin/python -m benchmarks.bench_controller

Times ``swarm_agent.core.control.control_step`` for one aircraft with 0, 8 and 32 neighbours whose
auxiliaries lie inside h_alpha (every avoidance term active), the same aircraft with 8 neighbours
and 1 or 25 ADS-B tracks (ArduPilot's list at most; half of them in a barrier inside its band,
half faster ones it sidesteps; docs/controller.md section 13), against the 8 neighbours alone
in the same run, and the batch form per aircraft; then the same rows through the compiled laws
the agents of ``agent_host`` run (``sim_bridge.batch.compiled_control.compiled_control_step``), as a
ratio of ``control_step`` in the same run. Prints the median of repeated runs.
"""

from __future__ import annotations

import math
import statistics
import timeit

import numpy as np

from swarm_agent.core.control import control_step
from swarm_agent.core.intruders import links
from swarm_agent.core.params import ControlGains, SwarmGeometry, VehicleParams

VEHICLE = VehicleParams(1.5, math.pi, 1.0, 10.0, 6.75, 0.35, 0.15, 2.39, 0.02)
GEOMETRY = SwarmGeometry(40.0, 4.0, 19.14, 24.86, 22.0, 0.1)


def case(n_rows: int, neighbours_per_row: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    gains = ControlGains.of([VEHICLE] * n_rows)
    aux = rng.uniform(-1000, 1000, (n_rows, 2))
    receiver = np.repeat(np.arange(n_rows), neighbours_per_row)
    angle = rng.uniform(-math.pi, math.pi, receiver.size)
    dist = rng.uniform(19.5, 21.9, receiver.size)  # inside h_alpha: every term is live
    neighbour_aux = aux[receiver] + dist[:, None] * np.stack((np.cos(angle), np.sin(angle)), 1)
    position = aux + rng.uniform(-5, 5, (n_rows, 2))
    return (
        position, rng.uniform(-math.pi, math.pi, n_rows), aux + 0.5, aux,
        aux + 30.0, np.tile([0.7, 0.7], (n_rows, 1)), receiver, neighbour_aux, gains, GEOMETRY,
    )


def with_traffic(args, tracks: int, seed: int = 1):
    """``case(1, M)``'s call with ``tracks`` intruders round the aircraft's auxiliary: the even ones
    within the bound and inside their band, the odd ones faster and closing."""
    rng = np.random.default_rng(seed)
    aux = args[3][0]
    a_i, h_i = GEOMETRY.r_alpha_m, GEOMETRY.h_alpha_m
    angle = rng.uniform(-math.pi, math.pi, tracks)
    dist = np.where(np.arange(tracks) % 2 == 0, rng.uniform(a_i + 0.5, h_i - 0.1, tracks), 40.0)
    position = aux + dist[:, None] * np.stack((np.cos(angle), np.sin(angle)), 1)
    speed = np.where(np.arange(tracks) % 2 == 0, 0.5 * VEHICLE.kappa_alpha_m_s, 20.0)
    velocity = -speed[:, None] * np.stack((np.cos(angle), np.sin(angle)), 1)  # toward the auxiliary
    intruders = links(np.zeros(tracks, dtype=np.intp), position, velocity, np.ones(tracks, dtype=bool),
                      np.array([a_i]), np.array([h_i]), VEHICLE.kappa_alpha_m_s)
    return (*args, "eq23", None, "eq15", intruders)


def per_call_us(args, number: int, step=control_step) -> float:
    runs = timeit.repeat(lambda: step(*args), number=number, repeat=7)
    return statistics.median(runs) / number * 1e6


def main() -> None:
    print("one aircraft (agent daemon):")
    for m in (0, 8, 32):
        print(f"  {m:>2} neighbours: {per_call_us(case(1, m), 2000):7.1f} us per aircraft-step")
    peers_only = per_call_us(case(1, 8), 2000)
    for tracks in (1, 25):
        t = per_call_us(with_traffic(case(1, 8), tracks), 2000)
        print(f"   8 neighbours and {tracks:>2} ADS-B tracks: {t:7.1f} us per aircraft-step, "
              f"{t / peers_only:.2f} x the 8 neighbours alone ({peers_only:.1f} us, this run)")
    print("batch form (per aircraft):")
    for n in (100, 1000):
        t = per_call_us(case(n, 8), 50)
        print(f"  N={n:>4}, 8 neighbours each: {t / n:7.2f} us per aircraft-step ({t:.0f} us per call)")
    from sim_bridge.batch.compiled_control import compiled_control_step, load

    load(case(1, 0)[8], GEOMETRY)
    print("one aircraft on the compiled laws (agent_host):")
    for m in (0, 8, 32):
        numpy_us = per_call_us(case(1, m), 2000)
        compiled_us = per_call_us(case(1, m), 2000, compiled_control_step)
        print(f"  {m:>2} neighbours: {compiled_us:7.1f} us per aircraft-step, {compiled_us / numpy_us:.2f} x "
              f"control_step ({numpy_us:.1f} us, this run)")


if __name__ == "__main__":
    main()
