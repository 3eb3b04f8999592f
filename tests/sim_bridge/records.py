"""A run record with known figures, for the tests of recording, metrics and run files."""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.output.recording import RunRecord

PARAMS = {
    "R_m": 40,
    "r_m": 4,
    "r_alpha_m": 19.14,
    "R_alpha_m": 24.86,
    "h_alpha_m": 22.0,
    "sigma": 0.1,
    "law": "eq23",
}


def head_on(t_end: float = 100.0, dt: float = 0.5, **kw) -> RunRecord:
    """Two vehicles on parallel lines 3 m apart flying at each other at 1 m/s.

    Vehicle 7: x = −50 + t, y = 0; vehicle 9: x = 50 − t, y = 3. Closest approach 3 m at t = 50.
    Auxiliaries sit 1 m outside each vehicle (y = −1 and y = 4): closest approach 5 m at t = 50,
    inside h_alpha = 22 m while |100 − 2t| < √459, i.e. |t − 50| < 10.71 s.
    Vehicle 7's desired point leads it by 10·exp(−t/10) m (converges); vehicle 9's sits 5 m
    to the side all along (never within r_b = 2 m).
    """
    t = np.arange(0.0, t_end + 1e-9, dt)
    k = t.shape[0]
    pos = np.zeros((k, 2, 2))
    pos[:, 0, 0] = -50.0 + t
    pos[:, 1, 0] = 50.0 - t
    pos[:, 1, 1] = 3.0
    aux = pos.copy()
    aux[:, 0, 1] -= 1.0
    aux[:, 1, 1] += 1.0
    des = pos.copy()
    des[:, 0, 0] += 10.0 * np.exp(-t / 10.0)
    des[:, 1, 1] += 5.0
    heading = np.zeros((k, 2))
    heading[:, 1] = math.pi
    om = np.full((k, 2), 0.1)
    if k > 20:
        om[20, 0] = -0.7
    args = dict(
        scenario="headon",
        mode="batch",
        step_s=0.01,
        params=PARAMS,
        ids=np.array([7, 9]),
        r_b_m=np.array([2.0, 2.0]),
        turn_rate_limit_rad_s=np.array([0.8, 0.8]),
        t_s=t,
        position_m=pos,
        heading_rad=heading,
        aux_position_m=aux,
        desired_position_m=des,
        turn_rate_rad_s=om,
        wall_time_s=4.0,
    )
    args.update(kw)
    return RunRecord(**args)
