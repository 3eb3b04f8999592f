"""Margins by design: what an implementation adds to the paper's continuous-time model, and
the radii that keep Theorems 4.1 and 5.1's conclusions true with it (docs/controller.md §10).

The proofs assume the aircraft turns at the commanded rate the instant it is computed, and
that every vehicle knows its neighbours' auxiliaries now. An agent computes at a control
period ``T`` and holds its command between ticks, its autopilot turns after a dead time ``d``
and through a lag ``tau``, and a neighbour's auxiliary is up to ``A`` old (latency, jitter,
the publication period and the states lost in a row). With ``v_a = v_d + kappa_o +
kappa_alpha``, the bound on an auxiliary's speed (eqs. 9, 12, 23), and ``v`` the aircraft's:

* ``heading_recovery`` ``max(0, r_phi + G - r_B)`` (``max(0, r_phi - r_B)`` under the standoff
  law, which has no branch cut: docs/controller.md section 12): eq. 15's ``phi^alpha = theta s(D)`` jumps by
  ``2 pi s(D)`` where ``theta`` crosses +-pi inside ``r_phi``, so an aircraft may leave ``r_phi``
  with any heading error ``|e| <= pi``, not the ``e = 0`` Theorem 4.1 assumes. Outside ``r_phi``
  eq. 14 (unsaturated, eq. 18) gives ``e' = -k e / (1 + |e|)`` and ``D' <= v_a - v cos e``, so
  ``D`` grows by at most ``G = int_{e*}^{pi} (v_a - v cos e)(1 + e) / (k e) de`` with
  ``cos e* = v_a / v`` (``heading_recovery_m``); a loop that acts ``T + tau + d`` late may hold
  ``e_h`` more (``held_error_rad``), which ``G`` then includes;
* ``control_period`` ``(v + v_a) T`` and ``turn_response`` ``(v + v_a)(tau + d)``: for that long
  an aircraft and its auxiliary may move apart at their speeds' sum before the heading law
  acts on it, so each aircraft is kept within ``r_B' = max(r_B, r_phi + G) + both`` of its
  auxiliary;
* ``aux_step`` ``2 max v_a T``: two auxiliaries advance a whole step on commands computed at
  its start, so they may close by that much past where the barrier would stop them;
* ``peer_age`` ``max v_a A``: a neighbour's auxiliary is where it was up to ``A`` ago.

The inflated radii are ``r^alpha' = r + 2 max r_B' + aux_step + peer_age`` and ``R^alpha' = R -
2 max r_B' - peer_age`` (Theorem 5.1 with ``r_B'``, and every auxiliary within ``R^alpha'``
heard); ``h^alpha`` stays where it is, or midway if the band moved past it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from swarm_agent.config.errors import Violation, settings_from_dict
from swarm_agent.core.params import ControlGains, SwarmGeometry

TERMS = ("heading_recovery", "control_period", "turn_response", "aux_step", "peer_age")
_QUADRATURE_POINTS = 4096  # midpoint rule on [e* - e_h, pi], where the integrand is smooth


@dataclass(frozen=True)
class Conditions:
    """What the implementation adds to the model, in seconds."""

    control_period_s: float  # T
    turn_lag_s: float = 0.0  # tau
    turn_delay_s: float = 0.0  # d
    peer_age_s: float = 0.0  # A: the oldest neighbour state still used

    @property
    def late_s(self) -> float:
        """T + tau + d: how late the heading loop acts on what it computes."""
        return self.control_period_s + self.turn_lag_s + self.turn_delay_s


@dataclass(frozen=True)
class Margins:
    terms_m: dict[str, float]  # each of TERMS, metres (the largest over the aircraft)
    r_b_m: tuple[float, ...]  # r_B' per aircraft
    geometry: SwarmGeometry  # the inflated radii
    loop_lag: float = 0.0  # max k (T + tau + d): at most 1/e for a heading loop that does not overshoot
    held_excess_rad: float = -math.inf  # max e_h - e*: below 0 for the aircraft to close on its auxiliary

    def report(self, given: SwarmGeometry) -> list[str]:
        lines = [f"  {name:<15} {value:10.4f} m" for name, value in self.terms_m.items()]
        g = self.geometry
        lines.append(f"  r_alpha {given.r_alpha_m:.4f} -> {g.r_alpha_m:.4f} m, h_alpha {given.h_alpha_m:.4f} -> "
                     f"{g.h_alpha_m:.4f} m, R_alpha {given.R_alpha_m:.4f} -> {g.R_alpha_m:.4f} m, "
                     f"max r_B {max(self.r_b_m):.4f} m")
        return lines


def held_error_rad(speed_m_s, aux_speed_m_s, r_phi_m, delay_s):
    """The heading error a loop that acts ``delay_s`` late (``T + tau + d``) may hold outside
    ``r_phi``: the aircraft turns at ``phi^alpha-dot`` as it was, not as it is, and the difference
    integrated telescopes to at most ``2 delay max |phi^alpha-dot|``, with ``|phi^alpha-dot| =
    |theta-dot| <= (v + v_a) / r_phi`` outside ``r_phi`` (eq. 16) whatever u^alpha does (eq. 23's
    switches included). Floats or arrays."""
    return 2.0 * np.asarray(delay_s, dtype=float) * (np.asarray(speed_m_s, dtype=float) + aux_speed_m_s) / r_phi_m


def heading_recovery_m(speed_m_s, aux_speed_m_s, k_heading_rad_s, error_rad=math.pi, held_rad=0.0):
    """The most an aircraft outside ``r_phi`` can gain on its auxiliary while eq. 14 brings a
    heading error ``error_rad`` (at most pi, wrapped) down, with ``held_rad`` (``held_error_rad``)
    more held by a late loop:

        G = int_{e* - e_h}^{e_0} (v_a - v cos(e + e_h))(1 + e) / (k e) de,   cos e* = v_a / v

    Outside ``r_phi``, ``phi^alpha = theta`` (eq. 15), so the aircraft flies at ``e`` off the
    line to its auxiliary and ``D' = u^alpha . (z^alpha - z)/D - v cos e <= v_a - v cos e``;
    with eq. 14 unsaturated (eq. 18) the error obeys ``e' = -k e / (1 + |e|)`` (Theorem 4.1's
    proof), ``dt = -(1 + e) / (k e) de``, and ``D`` grows only while ``e + e_h > e*``. The bound
    is reached when the auxiliary recedes along the line at ``v_a`` throughout
    (tests/swarm_agent/core/test_margins.py flies that manoeuvre). Finite for ``v_a <= v`` with
    ``e_h < e*``, and for ``v_a = v`` with ``e_h = 0`` (the integrand vanishes as ``e^2``);
    infinite where ``e_h >= e* > 0`` or ``e_h > 0 = e*``: the aircraft may never close. Floats or arrays."""
    v, v_a, k, e_0, held = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (
        speed_m_s, aux_speed_m_s, k_heading_rad_s, error_rad, held_rad)))
    e_star = np.arccos(np.clip(v_a / v, -1.0, 1.0))
    low = e_star - held
    finite = (low > 0.0) | (held == 0.0)
    low = np.maximum(low, 0.0)
    top = np.maximum(e_0, low)
    u = (np.arange(_QUADRATURE_POINTS) + 0.5) / _QUADRATURE_POINTS  # midpoints on [0, 1]
    e = low[..., None] + (top - low)[..., None] * u
    closing = v[..., None] * np.cos(np.minimum(e + held[..., None], math.pi))
    integrand = (v_a[..., None] - closing) * (1.0 + e) / (k[..., None] * e)
    out = np.where(finite, integrand.mean(axis=-1) * (top - low), np.inf)
    return float(out) if out.ndim == 0 else out


def margins(geometry: SwarmGeometry, gains: ControlGains, c: Conditions, heading_law: str = "eq15") -> Margins:
    """The terms, r_B' and the inflated radii for these conditions. Under the standoff law
    (docs/controller.md section 12) no branch cut throws the heading error at r_phi, and
    ``heading_recovery`` is only what r_phi exceeds r_B by."""
    v = gains.speed_m_s
    v_a = gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    late_s = c.late_s
    held = held_error_rad(v, v_a, gains.r_phi_m, late_s)
    if heading_law == "standoff":
        reach = gains.r_phi_m
    else:  # Theorem 4.1 with eq. 15's jump and the error a late loop holds
        reach = gains.r_phi_m + heading_recovery_m(v, v_a, gains.k_heading_rad_s, math.pi, held)
    per_aircraft = {"heading_recovery": np.maximum(0.0, reach - gains.r_b_m),
                    "control_period": (v + v_a) * c.control_period_s,
                    "turn_response": (v + v_a) * (c.turn_lag_s + c.turn_delay_s)}
    r_b = np.maximum(gains.r_b_m, reach) + per_aircraft["control_period"] + per_aircraft["turn_response"]
    terms = {name: float(x.max()) for name, x in per_aircraft.items()}
    terms["aux_step"] = float(2.0 * v_a.max() * c.control_period_s)
    terms["peer_age"] = float(v_a.max() * c.peer_age_s)
    widest = float(r_b.max())
    r_alpha = max(geometry.r_alpha_m, geometry.safe_distance_m + 2.0 * widest + terms["aux_step"] + terms["peer_age"])
    big_alpha = min(geometry.R_alpha_m, geometry.comm_range_m - 2.0 * widest - terms["peer_age"])
    h_alpha = geometry.h_alpha_m if r_alpha < geometry.h_alpha_m < big_alpha else 0.5 * (r_alpha + big_alpha)
    inflated = replace(geometry, r_alpha_m=r_alpha, R_alpha_m=big_alpha, h_alpha_m=h_alpha)
    loop = gains.k_heading_rad_s * late_s
    excess = np.where(held > 0.0, held - np.arccos(np.clip(v_a / v, -1.0, 1.0)), -np.inf)
    return Margins(terms, tuple(float(x) for x in r_b), inflated, float(loop.max()), float(excess.max()))


def check_margins(m: Margins) -> list[Violation]:
    """Refused when no bound was derived: a heading loop so late that it overshoots
    (``margin_heading_loop``, k (T + tau + d) > 1/e), or one that may hold a heading error at
    which the auxiliary outruns the aircraft (``margin_heading``, e_h >= e*); and when the
    inflated radii leave no band between r^alpha' and R^alpha' (``margin_room``)."""
    out = []
    if m.loop_lag > math.exp(-1.0):
        out.append(Violation("margin_heading_loop", (
            f"k (T + tau + d) = {m.loop_lag:.4g} exceeds 1/e: acting that late, eq. 14's loop overshoots and no "
            "bound on the distance to the auxiliary is derived; a smaller heading gain k or a shorter turn response "
            "would make one (swarm-sim design --control-rate --turn-response chooses k)")))
    if m.held_excess_rad >= 0.0:
        out.append(Violation("margin_heading", (
            f"the heading error a loop this late may hold, e_h = 2 (T + tau + d)(v + v_a) / r_phi, is "
            f"{m.held_excess_rad:.4g} rad beyond e* = arccos(v_a / v): at e_h the auxiliary may outrun its aircraft "
            "for as long as it recedes; a larger r_phi, a slower auxiliary (kappa^o + kappa^alpha below v - v_d) or a "
            "shorter turn response would bound it")))
    g = m.geometry
    if g.r_alpha_m < g.R_alpha_m:
        return out
    terms = ", ".join(f"{k} {v:.4g} m" for k, v in m.terms_m.items())
    return out + [Violation("margin_room", (
        f"with the margins ({terms}) r_alpha' = {g.r_alpha_m:.4g} m is not below R_alpha' = {g.R_alpha_m:.4g} m: "
        f"a range R above {needed_range_m(m, g.safe_distance_m):.4g} m, a smaller r_B, a larger heading gain k "
        "or a faster control rate would leave room"))]


def needed_range_m(m: Margins, safe_distance_m: float) -> float:
    """The communication range below which the margins leave no band: r^alpha' < R^alpha' needs
    ``R > r + 4 max r_B' + aux_step + 2 peer_age``."""
    return safe_distance_m + 4.0 * max(m.r_b_m) + m.terms_m["aux_step"] + 2.0 * m.terms_m["peer_age"]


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
