"""Controller parameters from an aircraft's limits, satisfying every rule of section 5.

Start from what a fixed-wing user knows: airspeed, bank limit, the speed the mission needs,
radio range and the separation to keep. The turn-rate limit is the coordinated-turn rate at
the bank limit, omega-bar = g tan(bank) / V. Then:

* ``k = f * omega-bar`` and ``r_phi`` the smallest radius with eq. 18 satisfied:
  ``k + 3 (1 + pi)(v + v_d) / r_phi <= omega-bar``, so omega is never saturated; for a loop
  that acts ``T + tau + d`` late (the conditions of the margins), also ``k (T + tau + d) < 1/e``
  and ``2 (T + tau + d)(v + v_a) / r_phi <= e* / 2``, ``cos e* = v_a / v`` (docs/controller.md
  section 10), so that the margins bound the distance to the auxiliary;
* ``r_B = r_phi``, the bound Theorem 4.1 proves for the vehicle-auxiliary distance;
* ``kappa^o = 0.5 (v - v_d)``, ``kappa^alpha = 0.4 (v - v_d)``: eqs. 9 and 12 with 10 % of the
  speed margin kept back for wind and model error; ``gamma = (v_d + kappa^o) / 2``;
* ``r^alpha = r + 2 max r_B``, ``R^alpha = R - 2 max r_B`` (Theorem 5.1), ``h^alpha`` midway.
  Without a given range, R is the smallest that leaves ``R^alpha - r^alpha = 0.2 r^alpha``; with
  the conditions of a run given (``core.margins.Conditions``), the smallest that leaves that band
  between the inflated ``r^alpha'`` and ``R^alpha'`` (docs/controller.md section 10).

Designed for a steady wind ``w`` (``core/wind.py``), the ground speed is taken on its
unfavourable side: omega-bar and eq. 18 at ``V + w``, the speed margin ``V - w - v_d``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from swarm_agent.core.frames import max_turn_rate_for_bank_limit
from swarm_agent.core.wind import tolerated_wind_m_s
from swarm_agent.config.errors import split
from swarm_agent.core.params import (
    HEADING_RATE_FACTOR,
    SwarmGeometry,
    VehicleParams,
    budget_speed_beyond_v,
    check_geometry,
    check_vehicle,
    heading_rate_budget,
    heading_rate_formula,
    heading_rate_rule,
)

DEFAULT_DESIRED_SPEED_FRACTION = 0.8
_R_PHI_MARGIN = 1.01  # stay 1 % inside eq. 18 so that round-off cannot tip it over
_AUX_BAND_FRACTION = 0.2
# The share of e* the held error may reach: half under eq. 15, whose heading_recovery integral grows
# without bound as e_h nears e*; all of it under the standoff law, which has no such term
# (docs/controller.md section 12).
_HELD_SHARE_OF_E_STAR = {"eq15": 0.5, "standoff": 1.0}


class DesignError(ValueError):
    """No parameter set exists for these limits; the message names the limit."""


@dataclass(frozen=True)
class AircraftLimits:
    name: str
    speed_m_s: float  # cruise airspeed held by the autopilot
    bank_limit_deg: float  # ROLL_LIMIT_DEG (ArduPlane) / FW_R_LIM (PX4)
    desired_speed_m_s: float | None = None  # v_d; default 0.8 of the slowest ground speed (v without wind)
    turn_efficiency: float = 1.0  # the airframe's turn rate at a bank over g tan(bank)/V (core/frames.py)

    @property
    def turn_rate_limit_rad_s(self) -> float:
        return float(max_turn_rate_for_bank_limit(math.radians(self.bank_limit_deg), self.speed_m_s,
                                                  self.turn_efficiency))

    def v_d(self, wind_m_s: float = 0.0) -> float:
        """The desired speed given, or by default 0.8 of the slowest ground speed, v - w."""
        if self.desired_speed_m_s is None:
            return DEFAULT_DESIRED_SPEED_FRACTION * (self.speed_m_s - wind_m_s)
        return self.desired_speed_m_s

    @classmethod
    def parse(cls, spec: str) -> "AircraftLimits":
        """``NAME:speed=20,bank=45[,desired=16][,efficiency=0.72]``."""
        name, sep, rest = spec.partition(":")
        if not sep or not name:
            raise DesignError(f"aircraft {spec!r}: expected NAME:speed=V,bank=DEG[,desired=VD][,efficiency=ETA]")
        values: dict[str, float] = {}
        for item in rest.split(","):
            key, _, text = item.partition("=")
            try:
                values[key.strip()] = float(text)
            except ValueError:
                raise DesignError(f"aircraft {name}: {item!r} is not KEY=NUMBER") from None
        unknown = set(values) - {"speed", "bank", "desired", "efficiency"}
        if unknown or not {"speed", "bank"} <= set(values):
            raise DesignError(f"aircraft {name}: needs speed= and bank= (and optionally desired=, efficiency=), "
                              f"got {sorted(values)}")
        limits = cls(name, values["speed"], values["bank"], values.get("desired"), values.get("efficiency", 1.0))
        limits.check()
        return limits

    def check(self) -> None:
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise DesignError(f"aircraft {self.name}: speed must be > 0 m/s, got {self.speed_m_s}")
        if not 0 < self.bank_limit_deg < 90:
            raise DesignError(f"aircraft {self.name}: bank limit must be in (0, 90) degrees, got {self.bank_limit_deg}")
        if not (math.isfinite(self.turn_efficiency) and 0 < self.turn_efficiency <= 1.5):
            raise DesignError(f"aircraft {self.name}: turn efficiency must be in (0, 1.5], got {self.turn_efficiency}")
        if not 0 < self.v_d() < self.speed_m_s:
            raise DesignError(
                f"aircraft {self.name}: desired speed v_d={self.v_d()} must be in (0, v={self.speed_m_s}) m/s; "
                "a constant-speed aircraft can only track a track slower than itself"
            )


@dataclass(frozen=True)
class SwarmDesign:
    aircraft: tuple[AircraftLimits, ...]
    vehicle_types: dict[str, VehicleParams]
    geometry: SwarmGeometry
    wind_m_s: float = 0.0  # the steady wind designed for
    heading_law: str = "eq15"  # params.HEADING_LAWS

    def margins(self) -> list[tuple[str, str, float, float]]:
        """(rule, aircraft or 'swarm', value, limit) with value <= limit required."""
        g = self.geometry
        max_r_b = max(p.r_b_m for p in self.vehicle_types.values())
        rows = [
            ("r_alpha >= r + 2 max r_B (Thm 5.1)", "swarm", g.safe_distance_m + 2 * max_r_b, g.r_alpha_m),
            ("R_alpha <= R - 2 max r_B (Thm 5.1)", "swarm", g.R_alpha_m, g.comm_range_m - 2 * max_r_b),
            ("R - r > 4 max r_B (sec. II-B)", "swarm", 4 * max_r_b, g.comm_range_m - g.safe_distance_m),
            ("r_alpha < h_alpha < R_alpha", "swarm", g.r_alpha_m, g.h_alpha_m),
        ]
        for name, p in self.vehicle_types.items():
            v, vd = p.speed_m_s, p.desired_speed_m_s
            rows += [
                ("v_d < v", name, vd, v),
                ("kappa_o < v - v_d (eq. 9)", name, p.kappa_o_m_s, v - vd),
                ("kappa_alpha <= v - v_d - kappa_o (eq. 12)", name, p.kappa_alpha_m_s, v - vd - p.kappa_o_m_s),
                ("gamma <= v_d + kappa_o (sec. 3)", name, p.gamma_m_s, vd + p.kappa_o_m_s),
                (f"{heading_rate_formula(self.heading_law)} <= omega_bar ({heading_rate_rule(self.heading_law)})", name,
                 heading_rate_budget(p, self.heading_law), p.turn_rate_limit_rad_s),
            ]
        if self.wind_m_s > 0:
            for a in self.aircraft:
                tolerated = tolerated_wind_m_s(self.vehicle_types[a.name], math.radians(a.bank_limit_deg),
                                               a.turn_efficiency, self.heading_law)
                rows += [(f"wind <= what {rule} tolerates", a.name, self.wind_m_s, w) for rule, w in tolerated.items()]
        return rows

    def report(self) -> str:
        g = self.geometry
        lines = ["Aircraft:"]
        for a in self.aircraft:
            p = self.vehicle_types[a.name]
            lines.append(
                f"  {a.name}: v = {a.speed_m_s:g} m/s, bank <= {a.bank_limit_deg:g} deg -> "
                f"omega_bar = {p.turn_rate_limit_rad_s:.4f} rad/s (turn radius {a.speed_m_s / p.turn_rate_limit_rad_s:.1f} m), "
                f"v_d = {p.desired_speed_m_s:g} m/s"
            )
            lines.append(
                f"    r_phi = r_B = {p.r_phi_m:.1f} m, k = {p.k_heading_rad_s:.4f} rad/s, "
                f"kappa_o = {p.kappa_o_m_s:.4f}, kappa_alpha = {p.kappa_alpha_m_s:.4f}, gamma = {p.gamma_m_s:.4f} m/s"
            )
        lines.append(
            f"Swarm: r = {g.safe_distance_m:g} m, r_alpha = {g.r_alpha_m:.1f} m, h_alpha = {g.h_alpha_m:.1f} m, "
            f"R_alpha = {g.R_alpha_m:.1f} m, R = {g.comm_range_m:.1f} m, sigma = {g.sigma:g}"
        )
        if self.wind_m_s > 0:
            lines.append(f"Designed for a steady wind of {self.wind_m_s:g} m/s: ground speed v - w .. v + w")
        lines.append("Rule margins (value <= limit):")
        for rule, who, value, limit in self.margins():
            lines.append(f"  {'ok ' if value <= limit + 1e-9 else 'BAD'} {who:>8}  {rule:<48} {value:12.4f} <= {limit:12.4f}  margin {limit - value:.4f}")
        return "\n".join(lines)

    def to_toml(self) -> str:
        g = self.geometry
        out = [
            "# Generated by swarm-sim design from: "
            + "; ".join(f"{a.name} v={a.speed_m_s:g} m/s bank={a.bank_limit_deg:g} deg" for a in self.aircraft)
            + (f"; for a steady wind of {self.wind_m_s:g} m/s" if self.wind_m_s > 0 else ""),
            *([f'# for [scenario] heading_law = "{self.heading_law}" (docs/controller.md section 12)']
              if self.heading_law != "eq15" else []),
            "",
            "[swarm]",
            f"comm_range_m = {g.comm_range_m:.2f}",
            f"safe_distance_m = {g.safe_distance_m:.2f}",
            f"r_alpha_m = {g.r_alpha_m:.2f}",
            f"R_alpha_m = {g.R_alpha_m:.2f}",
            f"h_alpha_m = {g.h_alpha_m:.2f}",
            f"sigma = {g.sigma:g}",
        ]
        for name, p in self.vehicle_types.items():
            out += ["", f"[vehicle_types.{name}]"]
            out += [f"{key} = {value!r}" for key, value in asdict(p).items()]
        return "\n".join(out) + "\n"

    def as_dict(self) -> dict:
        return {
            "wind_m_s": self.wind_m_s,
            "heading_law": self.heading_law,
            "geometry": asdict(self.geometry),
            "vehicle_types": {k: asdict(v) for k, v in self.vehicle_types.items()},
        }


def _round_up(x: float, step: float = 0.1) -> float:
    return math.ceil(x / step - 1e-9) * step


def design_vehicle(a: AircraftLimits, heading_gain_fraction: float = 0.2, wind_m_s: float = 0.0,
                   late_s: float = 0.0, heading_law: str = "eq15") -> VehicleParams:
    """``late_s``: how late the heading loop acts (T + tau + d); k is kept to at most 0.99 / (e late_s),
    inside the bound's condition (``margins.check_margins``, ``margin_heading_loop``). r_phi from
    eq. 18, or from the standoff law's budget under it (``heading_law``)."""
    if not 0 < heading_gain_fraction < 1:
        raise DesignError(f"heading gain fraction must be in (0, 1), got {heading_gain_fraction}")
    if not (math.isfinite(wind_m_s) and wind_m_s >= 0):
        raise DesignError(f"wind must be >= 0 m/s, got {wind_m_s}")
    a.check()
    v, vd = a.speed_m_s, a.v_d(wind_m_s)
    if not 0 < vd < v - wind_m_s:
        raise DesignError(
            f"aircraft {a.name}: in a {wind_m_s:g} m/s wind its ground speed falls to v - w = {v - wind_m_s:g} m/s, "
            f"not above v_d = {vd:g} m/s: a lower desired speed or a faster aircraft would make it possible")
    fastest = v + wind_m_s
    w_bar = float(max_turn_rate_for_bank_limit(math.radians(a.bank_limit_deg), fastest, a.turn_efficiency))
    k = heading_gain_fraction * w_bar
    if late_s > 0:
        k = min(k, _R_PHI_MARGIN ** -1 * math.exp(-1.0) / late_s)
    spare = v - wind_m_s - vd
    kappa_o, kappa_alpha = 0.5 * spare, 0.4 * spare
    v_a = vd + kappa_o + kappa_alpha  # the auxiliary's speed bound (eqs. 9, 12)
    relative = fastest + budget_speed_beyond_v(heading_law, vd, v_a)
    r_phi = _round_up(_R_PHI_MARGIN * HEADING_RATE_FACTOR[heading_law] * relative / (w_bar - k))
    if late_s > 0:
        # the heading error a late loop holds, 2 late (v + v_a) / r_phi, at most a share of e*: the
        # aircraft still closes on its auxiliary (margins.held_error_rad, margin_heading)
        e_star = math.acos(v_a / fastest)
        held_share = _HELD_SHARE_OF_E_STAR[heading_law]
        r_phi = max(r_phi, _round_up(_R_PHI_MARGIN * 2.0 * late_s * (fastest + v_a) / (held_share * e_star)))
    return VehicleParams(
        speed_m_s=v,
        turn_rate_limit_rad_s=w_bar,
        desired_speed_m_s=vd,
        r_phi_m=r_phi,
        r_b_m=r_phi,
        kappa_o_m_s=kappa_o,
        kappa_alpha_m_s=kappa_alpha,
        k_heading_rad_s=k,
        gamma_m_s=0.5 * (vd + kappa_o),
    )


def _range_for_margins(types: dict[str, VehicleParams], safe_distance_m: float, max_r_b: float, conditions,
                       heading_law: str) -> float:
    """The smallest R (to the metre) whose inflated band R^alpha' - r^alpha' is 0.2 r^alpha':
    R^alpha' - r^alpha' = R - (r + 4 max r_B' + aux_step + 2 peer_age) (``margins.needed_range_m``)."""
    from swarm_agent.core.margins import check_margins, margins, needed_range_m
    from swarm_agent.core.params import ControlGains

    provisional = SwarmGeometry.with_defaults(safe_distance_m + 10.0 * max_r_b, safe_distance_m, max_r_b)
    m = margins(provisional, ControlGains.of(list(types.values())), conditions, heading_law)
    unbounded = [p for p in check_margins(m) if p.rule != "margin_room"]
    if unbounded:
        raise DesignError("; ".join(map(str, unbounded)))
    r_alpha = safe_distance_m + 2.0 * max(m.r_b_m) + m.terms_m["aux_step"] + m.terms_m["peer_age"]
    return _round_up(needed_range_m(m, safe_distance_m) + _AUX_BAND_FRACTION * r_alpha, 1.0)


def design_swarm(
    aircraft: list[AircraftLimits],
    *,
    safe_distance_m: float,
    comm_range_m: float | None = None,
    heading_gain_fraction: float = 0.2,
    wind_m_s: float = 0.0,
    margin_conditions=None,
    heading_law: str = "eq15",
) -> SwarmDesign:
    """Propose a parameter set, or raise DesignError naming the limit that makes it impossible.
    ``margin_conditions`` (``core.margins.Conditions``): without a range, choose R so that the
    margins for those conditions leave a band."""
    if not aircraft:
        raise DesignError("no aircraft given")
    names = [a.name for a in aircraft]
    if len(set(names)) != len(names):
        raise DesignError(f"aircraft names must be unique, got {names}")
    if not (math.isfinite(safe_distance_m) and safe_distance_m > 0):
        raise DesignError(f"safe distance r must be > 0 m, got {safe_distance_m}")
    late_s = 0.0 if margin_conditions is None else margin_conditions.late_s
    types = {a.name: design_vehicle(a, heading_gain_fraction, wind_m_s, late_s, heading_law) for a in aircraft}
    widest = max(types, key=lambda n: types[n].r_b_m)
    max_r_b = types[widest].r_b_m
    r_alpha = safe_distance_m + 2 * max_r_b
    if comm_range_m is None and margin_conditions is not None:
        comm_range_m = _range_for_margins(types, safe_distance_m, max_r_b, margin_conditions, heading_law)
    elif comm_range_m is None:
        comm_range_m = _round_up(r_alpha * (1 + _AUX_BAND_FRACTION) + 2 * max_r_b, 1.0)
    elif not comm_range_m - safe_distance_m > 4 * max_r_b:
        a = next(x for x in aircraft if x.name == widest)
        raise DesignError(
            f"communication range R = {comm_range_m:g} m is too short: it must exceed r + 4 max r_B = "
            f"{safe_distance_m + 4 * max_r_b:.1f} m. r_B = r_phi = {max_r_b:.1f} m is set by eq. 18 for aircraft "
            f"{widest!r} (v = {a.speed_m_s:g} m/s, bank {a.bank_limit_deg:g} deg, v_d = {types[widest].desired_speed_m_s:g} m/s): "
            "a longer range, a higher bank limit or a lower desired speed would make it possible"
        )
    geometry = SwarmGeometry.with_defaults(comm_range_m, safe_distance_m, max_r_b)
    refusals, warnings = split(
        check_geometry(geometry, max_r_b)
        + [x for n, p in types.items() for x in check_vehicle(n, p, p.desired_speed_m_s, heading_law)]
    )
    problems = refusals + warnings
    if problems:  # the construction above should make this unreachable
        raise DesignError("; ".join(map(str, problems)))
    return SwarmDesign(tuple(aircraft), types, geometry, wind_m_s, heading_law)
