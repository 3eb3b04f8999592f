"""The simulated agents' controller on the batch kernel's compiled laws (``kernel.control_rows``).

``compiled_control_step`` takes and returns what ``swarm_agent.core.control.control_step`` does,
for the rows of one agent (or several), and computes it with the same row-wise functions of
``core.control`` compiled by numba, in place of the NumPy calls sized for swarms that cost an
agent's one row most of its controller time. Intruders (a barrier term and the sidestep) are
not compiled: a tick with ADS-B traffic to avoid runs ``control_step`` itself. The agent beside a
real autopilot (``swarm-agent``) runs ``control_step``; the agents of ``agent_host`` run this.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sim_bridge.batch import kernel
from swarm_agent.core import control
from swarm_agent.core.control import ControlOutput, HeadingCommand
from swarm_agent.core.params import HEADING_LAWS, ControlGains, SwarmGeometry


@lru_cache(maxsize=8)
def _radii(geometry: SwarmGeometry) -> tuple[float, ...]:
    return (float(geometry.r_alpha_m), float(geometry.h_alpha_m), float(geometry.R_alpha_m), float(geometry.sigma),
            float(control.sigma_h(geometry)), float(control.other_way_gradient(geometry)))


def compiled_control_step(position, heading_rad, target, aux_position, desired_position, desired_velocity,
                          receiver, neighbour_aux, gains: ControlGains, geometry: SwarmGeometry, law: str = "eq23",
                          ground_speed_m_s=None, heading_law: str = "eq15", intruders=None) -> ControlOutput:
    """``control_step``, compiled (see the module docstring)."""
    if intruders is not None and intruders.receiver.size > 0:
        return control.control_step(position, heading_rad, target, aux_position, desired_position, desired_velocity,
                                    receiver, neighbour_aux, gains, geometry, law, ground_speed_m_s, heading_law,
                                    intruders)
    if law not in control.TRACKING_LAWS:
        raise ValueError(f"law must be one of {control.TRACKING_LAWS}, got {law!r}")
    if heading_law not in HEADING_LAWS:
        raise ValueError(f"heading_law must be one of {HEADING_LAWS}, got {heading_law!r}")
    n = len(position)
    speed = gains.speed_m_s if ground_speed_m_s is None else ground_speed_m_s
    out = np.empty((9, n))
    kernel.control_rows(
        np.asarray(position, dtype=float), np.asarray(heading_rad, dtype=float), np.asarray(speed, dtype=float),
        np.asarray(target, dtype=float), np.asarray(aux_position, dtype=float),
        np.asarray(desired_position, dtype=float), np.asarray(desired_velocity, dtype=float),
        np.asarray(receiver, dtype=np.intp), np.asarray(neighbour_aux, dtype=float).reshape(-1, 2),
        (gains.turn_rate_limit_rad_s, gains.desired_speed_m_s, gains.r_phi_m, gains.kappa_o_m_s,
         gains.kappa_alpha_m_s, gains.k_heading_rad_s, gains.gamma_m_s),
        _radii(geometry), law, heading_law == "standoff", out)
    heading = HeadingCommand(out[0], out[1], out[2], out[3])
    return ControlOutput(out[0], out[4:6].T, out[6:8].T, out[8] > 0.0, heading)


def load(gains: ControlGains, geometry: SwarmGeometry) -> None:
    """The compiled laws loaded from numba's cache, or compiled into it first (once, tens of
    seconds): before an agent flies, so that no tick waits for it. One row with no links is
    enough, every call taking the same argument types."""
    one = np.zeros((1, 2))
    compiled_control_step(one, np.zeros(1), one, one + 1.0, one + 2.0, one, np.zeros(0, dtype=np.intp),
                          np.zeros((0, 2)), gains.take([0]), geometry, "eq23", np.ones(1))
