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
(``radio.hashed_key_uniform`` of the swarm's seed, the vehicle id and the step), so that an
encounter flown in a campaign's chunk gets the gusts it gets alone.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.radio import hashed_key_uniform
from sim_bridge.sitl.model import TURBULENCE_TC_S
from swarm_agent.core.frames import MIN_COS_CRAB

GUST_STREAMS = (np.uint64(11), np.uint64(12), np.uint64(13))  # two for the speed's normal draw, one for the direction


class Air:
    def __init__(self, wind_speed_m_s: float, wind_from_deg: float, turbulence_m_s: float, dt_s: float,
                 ids: np.ndarray, seeds: np.ndarray):
        towards = math.radians(wind_from_deg) + math.pi  # blowing towards, clockwise from north
        self.wind_en_m_s = np.array([wind_speed_m_s * math.sin(towards), wind_speed_m_s * math.cos(towards)])
        self.turbulence_m_s = turbulence_m_s
        self.keep = math.exp(-dt_s / TURBULENCE_TC_S)  # of the gust speed over a step
        self.ids = np.asarray(ids, dtype=np.uint64)
        self.seed_bases = np.asarray(seeds, dtype=np.uint64) & np.uint64(0xFFFFFFFF)
        self.gust_speed_m_s = np.zeros(len(ids))
        self.gust_en_m_s = np.zeros((len(ids), 2))

    def blow(self, step: int) -> None:
        """The gusts of step ``step``."""
        if self.turbulence_m_s == 0.0:
            return
        with np.errstate(over="ignore"):
            u1, u2, u3 = (hashed_key_uniform(self.seed_bases, self.ids, self.ids, np.uint64(step), stream)
                          for stream in GUST_STREAMS)
        self.gust_speed_m_s, self.gust_en_m_s[:, 0], self.gust_en_m_s[:, 1] = gust(
            self.gust_speed_m_s, self.keep, self.turbulence_m_s, u1, u2, u3)

    @property
    def drift_m_s(self) -> np.ndarray:
        """What the air adds to each aircraft's ground velocity, (N, 2)."""
        return self.wind_en_m_s + self.gust_en_m_s

    def course(self, heading_rad: np.ndarray, airspeed_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(course chi, ground speed |v_g|) of aircraft flying ``heading_rad`` at ``airspeed_m_s``."""
        drift = self.drift_m_s
        return course_over_ground(heading_rad, airspeed_m_s, drift[:, 0], drift[:, 1])


# Row-wise: arithmetic and ufuncs on floats or arrays, which the compiled kernel compiles too.


def gust(gust_speed_m_s, keep, turbulence_m_s, u1, u2, u3):
    """(gust speed, east, north) a step on: the Gauss-Markov speed from three uniform draws."""
    normal = np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)  # Box-Muller
    speed = keep * gust_speed_m_s + turbulence_m_s * math.sqrt(1.0 - keep * keep) * normal
    azimuth = 2.0 * np.pi * u3
    return speed, speed * np.cos(azimuth), speed * np.sin(azimuth)


def course_over_ground(heading_rad, airspeed_m_s, drift_east_m_s, drift_north_m_s):
    """(course chi, ground speed |v_g|) of v (cos psi, sin psi) plus the air's drift."""
    ve = airspeed_m_s * np.cos(heading_rad) + drift_east_m_s
    vn = airspeed_m_s * np.sin(heading_rad) + drift_north_m_s
    return np.arctan2(vn, ve), np.hypot(ve, vn)


def heading_rate(course_rate_rad_s, course_rad, ground_speed_m_s, heading_rad, airspeed_m_s, limit_rad_s):
    """psi-dot that turns the course at ``course_rate_rad_s``, within +-``limit_rad_s``."""
    cos_crab = np.maximum(np.cos(course_rad - heading_rad), MIN_COS_CRAB)
    rate = course_rate_rad_s * ground_speed_m_s / (airspeed_m_s * cos_crab)
    return np.minimum(np.maximum(rate, -limit_rad_s), limit_rad_s)
