"""Benchmark swarms at constant traffic density, shared by the benchmarks."""

from __future__ import annotations

import math

import numpy as np

from swarm_agent.config.scenario import Scenario, scenario_from_dict

# Table I's slower aircraft; R = 40 m, r = 4 m as in paper8.
TABLE_I_SLOW = {
    "speed_m_s": 1.5, "turn_rate_limit_rad_s": math.pi, "desired_speed_m_s": 1.0, "r_phi_m": 10.0,
    "r_b_m": 6.75, "kappa_o_m_s": 0.35, "kappa_alpha_m_s": 0.15, "k_heading_rad_s": 2.39, "gamma_m_s": 0.5,
}
COMM_RANGE_M = 40.0
SAFE_DISTANCE_M = 4.0
GRID_SPACING_M = 34.0  # > r_alpha + 2 r_B = 32.6 m, so the initial auxiliaries are separated


def dense_swarm(n: int, seed: int = 0, duration_s: float = 10.0, dt_s: float = 0.01) -> Scenario:
    """N aircraft on a jittered square grid (about 4 neighbours within R each), random tracks.

    The density is the same for every N: the area grows with N.
    """
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n))
    cells = np.array([(i % side, i // side) for i in range(n)], dtype=float) * GRID_SPACING_M
    start = cells + rng.uniform(-0.5, 0.5, (n, 2))
    heading = rng.uniform(-2.5, 2.5, n)  # reachable by Remark 4.1 for every heading used
    speed = TABLE_I_SLOW["desired_speed_m_s"]
    vehicles = [
        {
            "id": k + 1,
            "type": "slow",
            "initial_heading_rad": float(heading[k]),
            "trajectory": {
                "kind": "line",
                "start_m": [float(start[k, 0]), float(start[k, 1])],
                "velocity_m_s": [speed * math.cos(heading[k]), speed * math.sin(heading[k])],
            },
        }
        for k in range(n)
    ]
    raw = {
        "scenario": {"name": f"dense{n}", "duration_s": duration_s, "step_s": dt_s},
        "swarm": {"comm_range_m": COMM_RANGE_M, "safe_distance_m": SAFE_DISTANCE_M},
        "vehicle_types": {"slow": TABLE_I_SLOW},
        "vehicles": vehicles,
    }
    return scenario_from_dict(raw, source=f"dense{n}")
