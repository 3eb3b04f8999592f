"""Margins by design: what an implementation adds to the paper's continuous-time model, and
the radii that keep Theorems 4.1 and 5.1's conclusions true with it (docs/controller.md §10).

The proofs assume the aircraft turns at the commanded rate the instant it is computed, and
that every vehicle knows its neighbours' auxiliaries now. An agent computes at a control
period ``T`` and holds its command between ticks, its autopilot turns after a dead time ``d``
and through a lag ``tau``, and a neighbour's auxiliary is up to ``A`` old (latency, jitter,
the publication period and the states lost in a row). With ``v_a = v_d + kappa_o +
kappa_alpha``, the bound on an auxiliary's speed (eqs. 9, 12, 23), and ``v`` the aircraft's:

* ``control_period`` ``(v + v_a) T`` and ``turn_response`` ``(v + v_a)(tau + d)``: for that long
  an aircraft and its auxiliary may move apart at their speeds' sum before the heading law
  acts on it, so each aircraft is kept within ``r_B' = r_B + both`` of its auxiliary;
* ``aux_step`` ``2 max v_a T``: two auxiliaries advance a whole step on commands computed at
  its start, so they may close by that much past where the barrier would stop them;
* ``peer_age`` ``max v_a A``: a neighbour's auxiliary is where it was up to ``A`` ago.

The inflated radii are ``r^alpha' = r + 2 max r_B' + aux_step + peer_age`` and ``R^alpha' = R -
2 max r_B' - peer_age`` (Theorem 5.1 with ``r_B'``, and every auxiliary within ``R^alpha'``
heard); ``h^alpha`` stays where it is, or midway if the band moved past it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from swarm_agent.config.errors import Violation, settings_from_dict
from swarm_agent.core.params import ControlGains, SwarmGeometry

TERMS = ("control_period", "turn_response", "aux_step", "peer_age")


@dataclass(frozen=True)
class Conditions:
    """What the implementation adds to the model, in seconds."""

    control_period_s: float  # T
    turn_lag_s: float = 0.0  # tau
    turn_delay_s: float = 0.0  # d
    peer_age_s: float = 0.0  # A: the oldest neighbour state still used


@dataclass(frozen=True)
class Margins:
    terms_m: dict[str, float]  # each of TERMS, metres (the largest over the aircraft)
    r_b_m: tuple[float, ...]  # r_B' per aircraft
    geometry: SwarmGeometry  # the inflated radii

    def report(self, given: SwarmGeometry) -> list[str]:
        lines = [f"  {name:<15} {value:10.4f} m" for name, value in self.terms_m.items()]
        g = self.geometry
        lines.append(f"  r_alpha {given.r_alpha_m:.4f} -> {g.r_alpha_m:.4f} m, h_alpha {given.h_alpha_m:.4f} -> "
                     f"{g.h_alpha_m:.4f} m, R_alpha {given.R_alpha_m:.4f} -> {g.R_alpha_m:.4f} m, "
                     f"max r_B {max(self.r_b_m):.4f} m")
        return lines


def margins(geometry: SwarmGeometry, gains: ControlGains, c: Conditions) -> Margins:
    v = gains.speed_m_s
    v_a = gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    per_aircraft = {"control_period": (v + v_a) * c.control_period_s,
                    "turn_response": (v + v_a) * (c.turn_lag_s + c.turn_delay_s)}
    r_b = gains.r_b_m + per_aircraft["control_period"] + per_aircraft["turn_response"]
    terms = {name: float(x.max()) for name, x in per_aircraft.items()}
    terms["aux_step"] = float(2.0 * v_a.max() * c.control_period_s)
    terms["peer_age"] = float(v_a.max() * c.peer_age_s)
    widest = float(r_b.max())
    r_alpha = max(geometry.r_alpha_m, geometry.safe_distance_m + 2.0 * widest + terms["aux_step"] + terms["peer_age"])
    big_alpha = min(geometry.R_alpha_m, geometry.comm_range_m - 2.0 * widest - terms["peer_age"])
    h_alpha = geometry.h_alpha_m if r_alpha < geometry.h_alpha_m < big_alpha else 0.5 * (r_alpha + big_alpha)
    inflated = replace(geometry, r_alpha_m=r_alpha, R_alpha_m=big_alpha, h_alpha_m=h_alpha)
    return Margins(terms, tuple(float(x) for x in r_b), inflated)


def check_margins(m: Margins) -> list[Violation]:
    """Refused when the inflated radii leave no band between r^alpha' and R^alpha'."""
    g = m.geometry
    if g.r_alpha_m < g.R_alpha_m:
        return []
    terms = ", ".join(f"{k} {v:.4g} m" for k, v in m.terms_m.items())
    return [Violation("margin_room", (
        f"with the margins ({terms}) r_alpha' = {g.r_alpha_m:.4g} m is not below R_alpha' = {g.R_alpha_m:.4g} m: "
        "a longer range R, a smaller r_B or a faster control rate would leave room"))]


@dataclass(frozen=True)
class MarginSettings:
    """A scenario's or a campaign spec's ``[margins]`` table: whether the controller flies with
    the inflated radii, and how many peer states lost in a row the peer age covers."""

    apply: bool = False
    lost_states: int = 2

    @classmethod
    def from_dict(cls, raw, where: str = "margins") -> "MarginSettings":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "margins") -> list[Violation]:
        out = []
        if not isinstance(self.apply, bool):
            out.append(Violation("boolean", f"{where}.apply: must be true or false, got {self.apply!r}"))
        if isinstance(self.lost_states, bool) or not isinstance(self.lost_states, int) or self.lost_states < 0:
            out.append(Violation("non_negative", f"{where}.lost_states: must be an integer >= 0, got {self.lost_states!r}"))
        return out

    def peer_age_s(self, publish_period_s: float, latency_s: float, max_age_s: float) -> float:
        """The oldest state a receiver still uses: ``latency`` plus one publication period for
        the state itself and one for each of ``lost_states`` lost, never beyond ``max_age_s``
        (older states are not used)."""
        return min(max_age_s, latency_s + (1 + self.lost_states) * publish_period_s)
