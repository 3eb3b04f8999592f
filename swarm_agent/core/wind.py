"""What the paper's guarantee needs in a steady wind (docs/controller.md, "In wind").

The paper's vehicle holds one speed ``v`` over the ground. An aircraft holds its airspeed ``V``;
in a steady wind ``w`` its ground speed along a course is anywhere in ``[V - w, V + w]``, and
its course (the controller's phi) turns at ``eta g tan(bank) cos(crab) / |v_g|`` for a bank
(``frames.bank_for_course_rate``). Read with the ground speed on the unfavourable side, three
conditions keep Theorems 4.1 and 5.1 true:

* ``wind_speed_budget``: ``v_d + kappa_o + kappa_alpha <= V - w``. The auxiliary's speed
  (eqs. 9, 12) never exceeds the aircraft's slowest ground speed, so the distance to it still
  shrinks whenever the aircraft heads for it (Theorem 4.1).
* ``wind_heading_rate``: eq. 18 at the fastest ground speed,
  ``k + 3 (1 + pi)(V + w + v_d) / r_phi <= omega-bar`` (the standoff law's form
  ``k + 6 (V + w + v_a) / r_phi`` under it): phi^alpha-dot grows with the speed of the aircraft
  relative to its auxiliary.
* ``wind_turn_rate``: omega-bar reachable on every course, ``eta g tan(bank limit) / (V + w)
  >= omega-bar``: the bank a course rate needs is largest with the wind behind.

Each holds up to a wind speed, given by ``tolerated_wind_m_s``.
"""

from __future__ import annotations

import math

from swarm_agent.config.errors import Violation
from swarm_agent.core.frames import max_turn_rate_for_bank_limit
from swarm_agent.core.params import (
    HEADING_RATE_FACTOR,
    RULE_TOLERANCE,
    VehicleParams,
    heading_rate_budget,
    heading_rate_formula,
    heading_rate_rule,
    relative_speed_beyond_v,
)

WIND_RULES = ("wind_speed_budget", "wind_heading_rate", "wind_turn_rate")

def tolerated_wind_m_s(p: VehicleParams, bank_limit_rad: float, turn_efficiency: float,
                       heading_law: str = "eq15") -> dict[str, float]:
    """The strongest steady wind (m/s) in which each of ``WIND_RULES`` holds; negative when
    the rule is broken in still air."""
    v = p.speed_m_s
    coordinated = float(max_turn_rate_for_bank_limit(bank_limit_rad, 1.0, turn_efficiency))  # eta g tan(bank)
    rate_room = (p.turn_rate_limit_rad_s - p.k_heading_rad_s) * p.r_phi_m / HEADING_RATE_FACTOR[heading_law]
    return {
        "wind_speed_budget": v - (p.desired_speed_m_s + p.kappa_o_m_s + p.kappa_alpha_m_s),
        "wind_heading_rate": rate_room - v - relative_speed_beyond_v(p, heading_law),
        "wind_turn_rate": coordinated / p.turn_rate_limit_rad_s - v,
    }


def check_wind(who: str, p: VehicleParams, wind_m_s: float, bank_limit_rad: float,
               turn_efficiency: float, heading_law: str = "eq15") -> list[Violation]:
    """A warning for each condition of the guarantee that a steady ``wind_m_s`` breaks."""
    if wind_m_s <= 0.0:
        return []
    v, vd, w = p.speed_m_s, p.desired_speed_m_s, wind_m_s
    explain = {
        "wind_speed_budget": (
            f"v_d + kappa_o + kappa_alpha = {vd + p.kappa_o_m_s + p.kappa_alpha_m_s:.4g} m/s > v - w = {v - w:.4g} m/s: "
            "flying into the wind the aircraft may not keep up with its auxiliary"),
        "wind_heading_rate": (
            f"{heading_rate_rule(heading_law)} at the ground speed v + w: {heading_rate_formula(heading_law, '+w')} = "
            f"{heading_rate_budget(p, heading_law, w):.4g} > omega_bar = {p.turn_rate_limit_rad_s:.4g} rad/s"),
        "wind_turn_rate": (
            f"omega_bar = {p.turn_rate_limit_rad_s:.4g} rad/s is out of reach with the wind behind: "
            f"eta g tan(bank limit)/(v + w) = "
            f"{float(max_turn_rate_for_bank_limit(bank_limit_rad, v + w, turn_efficiency)):.4g} rad/s"),
    }
    out = []
    for rule, tolerated in tolerated_wind_m_s(p, bank_limit_rad, turn_efficiency, heading_law).items():
        if tolerated < w - RULE_TOLERANCE * max(1.0, w):
            out.append(Violation(rule, f"{who}: in a {w:g} m/s wind (this rule holds up to {tolerated:.3g} m/s), "
                                       f"{explain[rule]}", severity="warn"))
    return out


class WindWatch:
    """The wind the autopilot reports, judged against what one aircraft's parameters tolerate:
    ``observe`` returns the rules a wind newly breaks. A rule counts as kept again only once
    the wind is ``hysteresis_m_s`` below what it tolerates, so that an estimate wavering on
    the edge is warned of once."""

    def __init__(self, who: str, p: VehicleParams, bank_limit_rad: float, turn_efficiency: float,
                 hysteresis_m_s: float = 0.5, heading_law: str = "eq15"):
        self.who, self.p, self.bank_limit_rad, self.turn_efficiency = who, p, bank_limit_rad, turn_efficiency
        self.heading_law = heading_law
        self.tolerated = tolerated_wind_m_s(p, bank_limit_rad, turn_efficiency, heading_law)
        self.hysteresis_m_s = hysteresis_m_s
        self.broken: frozenset[str] = frozenset()
        self._least_tolerated_m_s = min(self.tolerated.values(), default=math.inf)

    def observe(self, wind_m_s: float) -> list[Violation]:
        if not math.isfinite(wind_m_s):
            return []
        if not self.broken and wind_m_s <= self._least_tolerated_m_s:  # every tick's case: nothing breaks
            return []
        return self._judge(wind_m_s)

    def _judge(self, wind_m_s: float) -> list[Violation]:
        kept = {r for r, w in self.tolerated.items() if wind_m_s < w - self.hysteresis_m_s}
        now = {r for r, w in self.tolerated.items() if wind_m_s > w} | (self.broken - kept)
        new, self.broken = now - self.broken, frozenset(now)
        if not new:
            return []
        return [x for x in check_wind(self.who, self.p, wind_m_s, self.bank_limit_rad, self.turn_efficiency,
                                      self.heading_law)
                if x.rule in new]
