"""Aircraft whose agent goes silent, for the batch simulator (a scenario's ``[silence]`` table).

A silent agent sends no more states and no more setpoints. Its aircraft does what ArduPlane
4.6.3 was measured to do (docs/mavlink.md, "When the agent stops"): it flies on its last
turn-rate setpoint for ``[batch] setpoint_lapse_s``, then turns to its GUIDED target point
(the loiter point its agent last set, at most ``[batch] reposition_period_s`` old) and orbits
it clockwise at ``[batch] loiter_radius_m``. Its peers see its states age and, after
``[batch] peer_stale_after_s``, keep clear of that loiter point: the ghost of the agent's
neighbour table (``swarm_agent.core.neighbours``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from sim_bridge.sitl.model import ORBIT_TURN_FACTOR, ModelParams
from swarm_agent.config.errors import Violation, settings_from_dict
from swarm_agent.core.frames import wrapped_pi


@dataclass(frozen=True)
class Silence:
    """``[silence]``: the vehicles whose agents stop, and when (swarm time)."""

    ids: tuple[int, ...] = ()
    after_s: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.ids, list):  # as TOML gives it
            object.__setattr__(self, "ids", tuple(self.ids))

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "silence") -> "Silence":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "silence") -> list[Violation]:
        out = []
        if not isinstance(self.ids, tuple) or not all(isinstance(i, int) and not isinstance(i, bool) for i in self.ids):
            out.append(Violation("ids", f"{where}.ids: must be a list of vehicle ids, got {self.ids!r}"))
        value = self.after_s
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
            out.append(Violation("non_negative", f"{where}.after_s: must be a finite number >= 0, got {value!r}"))
        return out


def orbit_turn_rate(x, y, heading_rad, centre_x, centre_y, radius_m, speed_m_s, limit_rad_s,
                    orbit_gain=ModelParams.orbit_gain, heading_gain_per_s=ModelParams.heading_gain_per_s):
    """Turn rate (CCW positive) that takes each aircraft onto a clockwise orbit of the centre:
    our SITL's orbit guidance (``sitl.model``, its gains), a vector field tangent on the circle,
    towards the centre far outside it, outwards inside, with the orbit's own rate -v/radius fed
    forward near the circle; saturated at the turn-rate limit. Row-wise, on floats or arrays
    (the compiled kernel compiles it too)."""
    dx = x - centre_x
    dy = y - centre_y
    distance = np.hypot(dx, dy)
    course = np.arctan2(dy, dx) - (0.5 * np.pi + np.arctan(orbit_gain * (distance - radius_m) / radius_m))
    near = (distance > 0.5 * radius_m) & (distance < 2.0 * radius_m)  # on the orbit, not on the way to it
    omega = near * (-speed_m_s / radius_m) + heading_gain_per_s * wrapped_pi(course - heading_rad)
    return np.minimum(np.maximum(omega, -limit_rad_s), limit_rad_s)


def orbit_radius_m(loiter_radius_m: float, speed_m_s: np.ndarray, limit_rad_s: np.ndarray) -> np.ndarray:
    """The radius flown: the loiter radius, never under ``ORBIT_TURN_FACTOR`` times the tightest
    turn v / omega-bar (as our SITL's ``sitl.model.orbit_radius_m``)."""
    return np.maximum(loiter_radius_m, ORBIT_TURN_FACTOR * speed_m_s / limit_rad_s)
