"""Controller parameters: frozen dataclasses and the paper's rules on them (docs/controller.md).

Each check returns every violated condition as a ``Violation`` naming the rule and the
offending values; callers raise ``ConfigError`` with the refusals. Warnings (eq. 18) are
returned, never raised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np

from swarm_agent.config.errors import Violation

# Comparisons on the edge of a rule (Table I sits on several) tolerate float round-off.
RULE_TOLERANCE = 1e-9

# The heading laws (``scenario.heading_law``, ``core.control``) and the bound each puts on
# |phi^alpha-dot| r_phi / (relative speed): eq. 18's 3 (1 + pi) for eq. 15, 6 for the standoff
# law (docs/controller.md sections 4 and 12).
HEADING_LAWS = ("eq15", "standoff")
HEADING_RATE_FACTOR = {"eq15": 3.0 * (1.0 + math.pi), "standoff": 6.0}


@dataclass(frozen=True)
class VehicleParams:
    """One aircraft's controller parameters (a column of Table I)."""

    speed_m_s: float  # v_i, constant airspeed
    turn_rate_limit_rad_s: float  # omega-bar_i
    desired_speed_m_s: float  # v^d_i, bound on |z^d-dot_i|
    r_phi_m: float  # r_phi_i of eq. 15
    r_b_m: float  # r_B_i, vehicle-auxiliary bound and convergence radius
    kappa_o_m_s: float  # kappa^o_i of eq. 9
    kappa_alpha_m_s: float  # kappa^alpha_i of eq. 12
    k_heading_rad_s: float  # k_i of eq. 14
    gamma_m_s: float  # gamma_i of eq. 23


VEHICLE_FIELDS = tuple(f.name for f in fields(VehicleParams))


@dataclass(frozen=True)
class SwarmGeometry:
    """Swarm-wide radii and the normalisation constant (section III, Theorem 5.1)."""

    comm_range_m: float  # R
    safe_distance_m: float  # r
    r_alpha_m: float  # r^alpha, auxiliary avoidance radius
    R_alpha_m: float  # R^alpha, auxiliary detection radius
    h_alpha_m: float  # h^alpha, where tracking stops and avoidance starts
    sigma: float  # sigma of eqs. 9 and 12

    @classmethod
    def with_defaults(
        cls,
        comm_range_m: float,
        safe_distance_m: float,
        max_r_b_m: float,
        *,
        r_alpha_m: float | None = None,
        R_alpha_m: float | None = None,
        h_alpha_m: float | None = None,
        sigma: float = 0.1,
    ) -> "SwarmGeometry":
        """r^alpha = r + 2 max r_B, R^alpha = R - 2 max r_B (Thm 5.1), h^alpha midway (section 6)."""
        r_alpha = safe_distance_m + 2.0 * max_r_b_m if r_alpha_m is None else r_alpha_m
        big_alpha = comm_range_m - 2.0 * max_r_b_m if R_alpha_m is None else R_alpha_m
        h_alpha = 0.5 * (r_alpha + big_alpha) if h_alpha_m is None else h_alpha_m
        return cls(comm_range_m, safe_distance_m, r_alpha, big_alpha, h_alpha, sigma)


@dataclass(frozen=True)
class ControlGains:
    """VehicleParams of N aircraft as (N,) arrays, the controller's vectorised view."""

    speed_m_s: np.ndarray
    turn_rate_limit_rad_s: np.ndarray
    desired_speed_m_s: np.ndarray
    r_phi_m: np.ndarray
    r_b_m: np.ndarray
    kappa_o_m_s: np.ndarray
    kappa_alpha_m_s: np.ndarray
    k_heading_rad_s: np.ndarray
    gamma_m_s: np.ndarray

    @classmethod
    def of(cls, vehicles: Sequence[VehicleParams]) -> "ControlGains":
        arrays = {}
        for name in VEHICLE_FIELDS:
            column = np.array([getattr(v, name) for v in vehicles], dtype=float)
            column.setflags(write=False)
            arrays[name] = column
        return cls(**arrays)

    def take(self, rows: np.ndarray | Sequence[int]) -> "ControlGains":
        return ControlGains(**{n: getattr(self, n)[np.asarray(rows)] for n in VEHICLE_FIELDS})

    def __len__(self) -> int:
        return len(self.speed_m_s)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def check_geometry(geometry: SwarmGeometry, max_r_b_m: float) -> list[Violation]:
    """The radius rules of section III and Theorem 5.1."""
    g = geometry
    out: list[Violation] = []
    chain = [
        ("r", g.safe_distance_m),
        ("r_alpha", g.r_alpha_m),
        ("h_alpha", g.h_alpha_m),
        ("R_alpha", g.R_alpha_m),
        ("R", g.comm_range_m),
    ]
    values = [v for _, v in chain]
    if not all(math.isfinite(v) for v in values) or not (
        0 < values[0] < values[1] < values[2] < values[3] < values[4]
    ):
        shown = " < ".join(f"{n}={_fmt(v)}" for n, v in chain)
        out.append(Violation("radius_order", f"needs 0 < r < r_alpha < h_alpha < R_alpha < R, got {shown}"))
    if g.r_alpha_m < g.safe_distance_m + 2 * max_r_b_m - RULE_TOLERANCE:
        out.append(Violation(
            "r_alpha_margin",
            f"needs r_alpha >= r + 2*max(r_B) = {_fmt(g.safe_distance_m + 2 * max_r_b_m)}, "
            f"got r_alpha={_fmt(g.r_alpha_m)}",
        ))
    if g.R_alpha_m > g.comm_range_m - 2 * max_r_b_m + RULE_TOLERANCE:
        out.append(Violation(
            "R_alpha_margin",
            f"needs R_alpha <= R - 2*max(r_B) = {_fmt(g.comm_range_m - 2 * max_r_b_m)}, "
            f"got R_alpha={_fmt(g.R_alpha_m)}",
        ))
    if not g.comm_range_m - g.safe_distance_m > 4 * max_r_b_m:
        out.append(Violation(
            "range_margin",
            f"needs R - r > 4*max(r_B) = {_fmt(4 * max_r_b_m)}, "
            f"got R - r = {_fmt(g.comm_range_m - g.safe_distance_m)}",
        ))
    if not (math.isfinite(g.sigma) and g.sigma > 0):
        out.append(Violation("sigma_positive", f"needs sigma > 0, got {_fmt(g.sigma)}"))
    return out


MAX_VEHICLE_PARAMETER = 1e6  # nothing comes near it or its inverse; far beyond, r_phi**3 overflows or vanishes


def check_vehicle(name: str, p: VehicleParams, max_track_speed_m_s: float | None,
                  heading_law: str = "eq15") -> list[Violation]:
    """The per-vehicle rules: positivity, speed margins (section II-B), gains (eqs. 9, 12, 18 or
    its standoff form, 23)."""
    out: list[Violation] = []
    for field_name in VEHICLE_FIELDS:
        value = getattr(p, field_name)
        if not (math.isfinite(value) and value > 0):
            out.append(Violation("positive", f"{name}.{field_name}: must be a finite number > 0, got {value!r}"))
        elif not 1.0 / MAX_VEHICLE_PARAMETER <= value <= MAX_VEHICLE_PARAMETER:
            out.append(Violation("magnitude", f"{name}.{field_name}: must be in [{1.0 / MAX_VEHICLE_PARAMETER:g}, "
                                              f"{MAX_VEHICLE_PARAMETER:g}], got {value!r}"))
    if out:
        return out
    v, vd = p.speed_m_s, p.desired_speed_m_s
    if not vd < v:
        out.append(Violation("desired_speed", f"{name}: needs v_d < v, got v_d={_fmt(vd)}, v={_fmt(v)}"))
    if max_track_speed_m_s is not None and max_track_speed_m_s > vd + RULE_TOLERANCE:
        out.append(Violation(
            "track_speed",
            f"{name}: needs |z_d'| <= v_d on the whole trajectory, "
            f"got |z_d'| up to {_fmt(max_track_speed_m_s)} > v_d={_fmt(vd)}",
        ))
    if not p.kappa_o_m_s < v - vd:
        out.append(Violation(
            "kappa_o", f"{name}: needs 0 < kappa_o < v - v_d = {_fmt(v - vd)}, got kappa_o={_fmt(p.kappa_o_m_s)}"
        ))
    if p.kappa_alpha_m_s > v - vd - p.kappa_o_m_s + RULE_TOLERANCE:
        out.append(Violation(
            "kappa_alpha",
            f"{name}: needs 0 < kappa_alpha <= v - v_d - kappa_o = {_fmt(v - vd - p.kappa_o_m_s)}, "
            f"got kappa_alpha={_fmt(p.kappa_alpha_m_s)}",
        ))
    if p.gamma_m_s > vd + p.kappa_o_m_s + RULE_TOLERANCE:
        out.append(Violation(
            "gamma", f"{name}: needs 0 < gamma <= v_d + kappa_o = {_fmt(vd + p.kappa_o_m_s)}, got gamma={_fmt(p.gamma_m_s)}"
        ))
    needed = heading_rate_budget(p, heading_law)
    if needed > p.turn_rate_limit_rad_s + RULE_TOLERANCE:
        out.append(Violation(
            "turn_rate_budget",
            f"{name}: {heading_rate_rule(heading_law)} needs {heading_rate_formula(heading_law)} = {_fmt(needed)} "
            f"<= omega_bar={_fmt(p.turn_rate_limit_rad_s)}; omega will be saturated",
            severity="warn",
        ))
    return out


def relative_speed_beyond_v(p: VehicleParams, heading_law: str = "eq15") -> float:
    """What the turn-rate budget adds to the aircraft's speed for its speed relative to its
    auxiliary (``budget_speed_beyond_v``)."""
    aux_speed = p.desired_speed_m_s + p.kappa_o_m_s + p.kappa_alpha_m_s
    return budget_speed_beyond_v(heading_law, p.desired_speed_m_s, aux_speed)


def budget_speed_beyond_v(heading_law: str, desired_speed_m_s: float, aux_speed_m_s: float) -> float:
    """v_d as eq. 18 is printed, the auxiliary's bound v_a = v_d + kappa_o + kappa_alpha under the
    standoff law (docs/controller.md section 12)."""
    return aux_speed_m_s if heading_law == "standoff" else desired_speed_m_s


def heading_rate_budget(p: VehicleParams, heading_law: str = "eq15", wind_m_s: float = 0.0) -> float:
    """The turn rate the heading law may ask for, at most: the left side of eq. 18, or of its
    standoff form k + 6 (v + v_a) / r_phi, with the ground speed ``v + wind_m_s``."""
    relative = p.speed_m_s + wind_m_s + relative_speed_beyond_v(p, heading_law)
    return p.k_heading_rad_s + HEADING_RATE_FACTOR[heading_law] * relative / p.r_phi_m


def heading_rate_rule(heading_law: str) -> str:
    return "eq. 18" if heading_law == "eq15" else "the standoff law's budget"


def heading_rate_formula(heading_law: str, wind: str = "") -> str:
    """The budget's left side as the rules print it (``wind`` e.g. "+w")."""
    if heading_law == "standoff":
        return f"k + 6(v{wind}+v_a)/r_phi"
    return f"k + 3(1+pi)(v{wind}+v_d)/r_phi"


def check_initial_aux(ids: Sequence[int], aux_position: np.ndarray, geometry: SwarmGeometry) -> list[Violation]:
    """Theorem 5.1's premise: initial auxiliaries pairwise farther apart than r^alpha."""
    from scipy.spatial import cKDTree  # a third of a second: not in every agent's and SITL's start

    pts = np.asarray(aux_position, dtype=float)
    pairs = cKDTree(pts).query_pairs(geometry.r_alpha_m, output_type="ndarray")
    out: list[Violation] = []
    for a, b in sorted(map(tuple, pairs)):
        d = float(np.hypot(*(pts[a] - pts[b])))
        out.append(Violation(
            "initial_aux_separation",
            f"vehicles {ids[a]} and {ids[b]}: initial auxiliaries {_fmt(d)} m apart, "
            f"needs > r_alpha={_fmt(geometry.r_alpha_m)}",
        ))
    return out
