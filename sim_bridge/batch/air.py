"""The air the batch simulator's aircraft fly in: a steady wind and SIM_WIND_TURB turbulence
(a scenario's ``[batch] wind_speed_m_s``, ``wind_from_deg``, ``wind_turbulence_m_s``, the
names and meanings of ``[sitl]``'s).

An aircraft flies at its airspeed v along its heading psi, and moves over the ground at
v_g = v (cos psi, sin psi) + w + gust. The controller sees what the agent sees, the course
chi = atan2(v_g) and the ground speed |v_g| (``control.heading_command``). Its command omega is
a course rate; the agent turns it into the bank that gives it (``frames.bank_for_course_rate``),
which here is the heading rate psi-dot = omega |v_g| / (v cos(chi - psi)), within the
aircraft's turn-rate limit omega-bar (the paper's bound on psi-dot, as a bank limit bounds it).

Turbulence is our SITL's model of ArduPilot's (``sitl.model.Turbulence``): a gust whose speed
is a Gauss-Markov process of standard deviation ``wind_turbulence_m_s`` and time constant
``TURBULENCE_TC_S``, in a direction drawn anew at every step. Its draws are counter-based
(``radio.hashed_uniform`` of the swarm's seed, the vehicle id and the step), so that an
encounter flown in a campaign's chunk gets the gusts it gets alone.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.radio import hashed_uniform
from sim_bridge.sitl.model import TURBULENCE_TC_S
from swarm_agent.core.frames import MIN_COS_CRAB

_GUST_STREAMS = (11, 12, 13)  # two for the speed's normal draw, one for the direction


class Air:
    def __init__(self, wind_speed_m_s: float, wind_from_deg: float, turbulence_m_s: float, dt_s: float,
                 ids: np.ndarray, seeds: np.ndarray):
        towards = math.radians(wind_from_deg) + math.pi  # blowing towards, clockwise from north
        self.wind_en_m_s = np.array([wind_speed_m_s * math.sin(towards), wind_speed_m_s * math.cos(towards)])
        self.turbulence_m_s = turbulence_m_s
        self._keep = math.exp(-dt_s / TURBULENCE_TC_S)
        self._ids, self._seeds = ids, seeds
        self._gust_speed = np.zeros(len(ids))
        self.gust_en_m_s = np.zeros((len(ids), 2))

    def blow(self, step: int) -> None:
        """The gusts of step ``step``."""
        if self.turbulence_m_s == 0.0:
            return
        u1, u2, u3 = (hashed_uniform(self._seeds, self._ids, self._ids, step, stream) for stream in _GUST_STREAMS)
        normal = np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)  # Box-Muller
        self._gust_speed = self._keep * self._gust_speed + self.turbulence_m_s * math.sqrt(1.0 - self._keep**2) * normal
        azimuth = 2.0 * np.pi * u3
        self.gust_en_m_s[:, 0] = self._gust_speed * np.cos(azimuth)
        self.gust_en_m_s[:, 1] = self._gust_speed * np.sin(azimuth)

    @property
    def drift_m_s(self) -> np.ndarray:
        """What the air adds to each aircraft's ground velocity, (N, 2)."""
        return self.wind_en_m_s + self.gust_en_m_s

    def course(self, heading_rad: np.ndarray, airspeed_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(course chi, ground speed |v_g|) of aircraft flying ``heading_rad`` at ``airspeed_m_s``."""
        drift = self.drift_m_s
        ve = airspeed_m_s * np.cos(heading_rad) + drift[:, 0]
        vn = airspeed_m_s * np.sin(heading_rad) + drift[:, 1]
        return np.arctan2(vn, ve), np.hypot(ve, vn)

    @staticmethod
    def heading_rate(course_rate_rad_s: np.ndarray, course_rad: np.ndarray, ground_speed_m_s: np.ndarray,
                     heading_rad: np.ndarray, airspeed_m_s: np.ndarray, limit_rad_s: np.ndarray) -> np.ndarray:
        """psi-dot that turns the course at ``course_rate_rad_s``, within +-``limit_rad_s``."""
        cos_crab = np.maximum(np.cos(course_rad - heading_rad), MIN_COS_CRAB)
        rate = course_rate_rad_s * ground_speed_m_s / (airspeed_m_s * cos_crab)
        return np.clip(rate, -limit_rad_s, limit_rad_s)
