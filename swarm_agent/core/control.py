"""The paper's controller: potentials, auxiliary system and heading control (pure, no I/O).

Every function is vectorised over vehicles. One aircraft (the agent daemon) is the N = 1 case
with its neighbour list; the batch simulator passes all N aircraft at once. Neighbour
information arrives as *directed links*: ``receiver[m]`` is the row of the vehicle that hears
link ``m`` and ``neighbour_aux[m]`` the auxiliary position ``z^alpha_j`` it heard.

Frame: local East-North metres, heading ``phi`` counter-clockwise from east, turn rate
``omega`` counter-clockwise positive (docs/controller.md, section 8).

Equation numbers refer to the paper; docs/controller.md restates them and the choices made here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_agent.core.frames import wrap_pi, wrapped_pi
from swarm_agent.core.intruders import IntruderLinks, Sidestep, sidestep, without_part_toward
from swarm_agent.core.params import HEADING_LAWS, ControlGains, SwarmGeometry

TRACKING_LAWS = ("eq23", "eq9", "budget")
# The standoff law's inner radius, as a share of r_phi: inside it the aircraft heads straight away
# from its auxiliary. At 1/6 its guidance field's gradient is at most 6 / r_phi
# (params.HEADING_RATE_FACTOR; docs/controller.md section 12).
STANDOFF_INNER = 1.0 / 6.0
# The budget law's rotation turns the other way round the threats where the candidate grazes them
# that way: it and the desired point lead that way by more than this sine (60 degrees off the
# threats' gradient), and the threats are no nearer than one neighbour this share of the way from
# h^alpha into [r^alpha, h^alpha] (docs/controller.md section 11).
OTHER_WAY_SIN = 0.87
OTHER_WAY_DEPTH = 0.1

# Inside the avoidance radius the printed formula gives A = 0 and no gradient, which would
# switch repulsion off exactly where it is needed most. The auxiliaries never get there
# (Theorem 5.1) in continuous time; should discrete time or stale peer data ever put them
# there, distances are clamped just outside ``a`` so that repulsion stays at its maximum.
_INSIDE_A_CLAMP = 1.0 + 1e-9
_D_EPS_M = 1e-9


# --- Potentials (eqs. 2-5) -------------------------------------------------------------


def _clamped_d2(d2: np.ndarray, a: float) -> np.ndarray:
    return np.maximum(d2, a * a * _INSIDE_A_CLAMP)


def avoidance_from_d2(d2: np.ndarray, a: float, b: float) -> np.ndarray:
    """A as a function of the squared distance (eq. 3): 0 beyond b, -> inf as d -> a+."""
    return avoidance_of_squared(np.asarray(d2, dtype=float), a, b)


def avoidance_of_squared(d2, a, b):
    """``avoidance_from_d2`` of a float or a float array."""
    d2 = _clamped_d2(d2, a)
    ratio = np.minimum(0.0, (d2 - b * b) / (d2 - a * a))
    return ratio * ratio


def avoidance(v: np.ndarray, w: np.ndarray, a: float, b: float) -> np.ndarray:
    """A(v, w, a, b) of eq. 3, over the last axis."""
    d = np.asarray(v) - np.asarray(w)
    return avoidance_from_d2(np.einsum("...i,...i->...", d, d), a, b)


def avoidance_gradient_coeff(d2: np.ndarray, a: float, b: float) -> np.ndarray:
    """Scalar c(d^2) with dA/dv = c * (v - w) (eq. 5); c <= 0 for a < d < b, 0 beyond b."""
    a2, b2 = a * a, b * b
    delta = np.maximum(d2, a2 * _INSIDE_A_CLAMP) - a2
    return (4.0 * (b2 - a2)) * np.minimum(d2 - b2, 0.0) / (delta * delta * delta)


def avoidance_gradient(v: np.ndarray, w: np.ndarray, a: float, b: float) -> np.ndarray:
    """dA(v, w, a, b)/dv of eq. 5 (points from v toward w inside b)."""
    d = np.asarray(v, dtype=float) - np.asarray(w, dtype=float)
    d2 = np.einsum("...i,...i->...", d, d)
    return avoidance_gradient_coeff(d2, a, b)[..., None] * d


def other_way_gradient(geometry: SwarmGeometry) -> float:
    """|c| of one neighbour ``OTHER_WAY_DEPTH`` of the way from h^alpha toward r^alpha: the
    budget law's rotation may turn the other way round weaker threats only."""
    r, h = geometry.r_alpha_m, geometry.h_alpha_m
    d = h - OTHER_WAY_DEPTH * (h - r)
    return float(-avoidance_gradient_coeff(d * d, r, h) * d)


def sigma_h(geometry: SwarmGeometry) -> float:
    """sigma_h of eq. 9: the value of A(., ., r^alpha, R^alpha) at distance h^alpha."""
    h2, big2, small2 = geometry.h_alpha_m**2, geometry.R_alpha_m**2, geometry.r_alpha_m**2
    return (h2 - big2) ** 2 / (h2 - small2) ** 2


# --- Auxiliary system (eqs. 8-13, 23) ----------------------------------------------------
#
# The per-step code below works on x and y columns separately and avoids np.where/np.stack:
# for the one-aircraft case each NumPy call costs about a microsecond, and the agent's control
# tick must stay well inside its budget.
#
# The row-wise laws (``auxiliary_velocities``, ``turn_rate``) take floats or float arrays and
# use arithmetic and NumPy ufuncs alone: the batch simulator's compiled kernel
# (``sim_bridge.batch.kernel``) compiles these very functions with numba and calls them row by row.


def _pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.empty((x.shape[0], 2))
    out[:, 0] = x
    out[:, 1] = y
    return out


def _normalise(x, y, sigma):
    """(x, y) / (|(x, y)| + sigma), row-wise: the saturating normalisation of eqs. 9 and 12."""
    scale = 1.0 / (np.hypot(x, y) + sigma)
    return x * scale, y * scale


def tracking_candidate(target_x, target_y, desired_x, desired_y, desired_vx, desired_vy,
                       kappa_o, desired_speed, sigma, law):
    """First factor of eq. 9: z^d-dot - kappa^o (z^o - z^d) / (|.| + sigma); with ``law =
    "budget"`` kappa^o gains the speed the desired track leaves unused."""
    ex, ey = _normalise(target_x - desired_x, target_y - desired_y, sigma)
    if law == "budget":
        # catch up with the speed the desired track leaves unused: |candidate| <= v^d + kappa^o still
        unused = desired_speed - np.hypot(desired_vx, desired_vy)
        kappa_o = kappa_o + np.maximum(unused, 0.0)
    return desired_vx - kappa_o * ex, desired_vy - kappa_o * ey


def rotated_tracking(track_x, track_y, cx, cy, gamma, law, toward_x, toward_y, other_way_below):
    """u^o of eq. 23 and whether its rotation is active: gamma [-c_2, c_1] / |c| where the
    candidate closes on a threat (c . candidate >= 0), the tracking candidate elsewhere.

    With ``law = "budget"`` (docs/controller.md section 11) the rotation moves at the
    candidate's own component along it where that is faster than gamma, and it turns the other
    way, along -[-c_2, c_1], where the candidate grazes the threats that way: both the
    candidate and the way to its desired point (``toward`` = z^d - z^o) lead round them that
    way by more than ``OTHER_WAY_SIN`` of their length, and the threats are weak, |c| below
    ``other_way_below`` (``other_way_gradient``). Either way c . u^o = 0 and
    |u^o| = max(gamma, |candidate . [-c_2, c_1]| / |c|)."""
    c_norm = np.hypot(cx, cy)
    avoiding = (c_norm > 0.0) & (cx * track_x + cy * track_y >= 0.0)
    inv_c = 1.0 / (c_norm + (c_norm == 0.0))
    speed = gamma
    if law == "budget":
        along = (cx * track_y - cy * track_x) * inv_c  # the candidate's component along [-c_2, c_1]
        toward = (cx * toward_y - cy * toward_x) * inv_c  # and the desired point's
        other_way = (c_norm < other_way_below) & (along < -OTHER_WAY_SIN * np.hypot(track_x, track_y)) & (
            toward < -OTHER_WAY_SIN * np.hypot(toward_x, toward_y))
        side = 1.0 - 2.0 * other_way
        speed = side * np.maximum(gamma, side * along)  # at the candidate's pace where it beats gamma
    rotate_scale = avoiding * speed * inv_c
    keep = 1.0 - avoiding
    return keep * track_x - rotate_scale * cy, keep * track_y + rotate_scale * cx, avoiding


def faded_tracking(track_x, track_y, detection_sum, sigma_h_value):
    """u^o of eq. 9: the candidate faded by max{0, 1 - sum_j A(., ., r^alpha, R^alpha) / sigma_h},
    and whether it is faded."""
    fade = np.maximum(0.0, 1.0 - detection_sum / sigma_h_value)
    return track_x * fade, track_y * fade, fade < 1.0


def sidestepped_tracking(uo_x, uo_y, cx, cy, escape_x, escape_y, escaping):
    """u^o where ``escaping``: the sidestep (``core.intruders.sidestep``) less its part toward the
    threats, so that c . u^o <= 0 still holds (docs/controller.md section 13); u^o elsewhere."""
    ex, ey = without_part_toward(escape_x, escape_y, cx, cy)
    keep = 1.0 - escaping
    return keep * uo_x + escaping * ex, keep * uo_y + escaping * ey


def auxiliary_velocities(target_x, target_y, aux_x, aux_y, desired_x, desired_y, desired_vx, desired_vy,
                         cx, cy, detection_sum, kappa_o, kappa_alpha, gamma, desired_speed,
                         sigma, sigma_h_value, other_way_below, law):
    """(u^o_x, u^o_y, u^alpha_x, u^alpha_y, avoiding) of eqs. 9 or 23 and 12-13, row-wise, from
    the threat gradient c_i (peers' and barrier intruders') and (eq. 9 only) the sum of A(., .,
    r^alpha, R^alpha) over the links."""
    track_x, track_y = tracking_candidate(target_x, target_y, desired_x, desired_y, desired_vx, desired_vy,
                                          kappa_o, desired_speed, sigma, law)
    if law != "eq9":
        uo_x, uo_y, avoiding = rotated_tracking(track_x, track_y, cx, cy, gamma, law,
                                                desired_x - target_x, desired_y - target_y, other_way_below)
    else:
        uo_x, uo_y, avoiding = faded_tracking(track_x, track_y, detection_sum, sigma_h_value)
    # dV_i/dz^alpha_i of eq. 13, then eq. 12.
    gx, gy = _normalise(aux_x - target_x + cx, aux_y - target_y + cy, sigma)
    return uo_x, uo_y, uo_x - kappa_alpha * gx, uo_y - kappa_alpha * gy, avoiding


class AuxiliaryCommand(NamedTuple):
    """Velocities of the target z^o and the auxiliary z^alpha, and what drove them."""

    target_velocity: np.ndarray  # u^o_i, (N, 2) m/s
    aux_velocity: np.ndarray  # u^alpha_i, (N, 2) m/s
    threat_gradient: np.ndarray  # c_i = sum_j dA(z^a_i, z^a_j, r^a, h^a)/dz^a_i (+ barrier intruders'), (N, 2)
    avoiding: np.ndarray  # (N,) bool: eq. 23's rotation active, eq. 9's tracking faded, or a sidestep
    sidestep: Sidestep | None = None  # against intruders outside Theorem 13.1's condition


def auxiliary_command(
    target: np.ndarray,
    aux_position: np.ndarray,
    desired_position: np.ndarray,
    desired_velocity: np.ndarray,
    receiver: np.ndarray,
    neighbour_aux: np.ndarray,
    gains: ControlGains,
    geometry: SwarmGeometry,
    law: str = "eq23",
    intruders: IntruderLinks | None = None,
) -> AuxiliaryCommand:
    """u^o_i (eq. 9, 23, or 23 within the speed budget) and u^alpha_i (eqs. 12-13) for every row.

    ``law = "budget"`` is eq. 23 with three changes that keep its safety conditions, c . u^o <= 0
    and |u^o| <= v^d + kappa^o (docs/controller.md section 11): the tracking candidate closes
    on z^d at kappa^o plus the speed the desired track leaves unused, the rotation moves at
    the candidate's own component along it wherever that is faster than gamma, and it turns
    the other way round weak threats where the candidate and the desired point graze them that way.

    ``target`` z^o, ``aux_position`` z^alpha, ``desired_*`` z^d and z^d-dot, all (N, 2).
    ``receiver`` (M,) int rows and ``neighbour_aux`` (M, 2): the links heard this step.
    ``intruders``: the traffic each row avoids (docs/controller.md section 13): a barrier term in
    c_i, or the sidestep in u^o.
    """
    if law not in TRACKING_LAWS:
        raise ValueError(f"law must be one of {TRACKING_LAWS}, got {law!r}")
    n = aux_position.shape[0]
    ax, ay = aux_position[:, 0], aux_position[:, 1]
    ox = ax[receiver] - neighbour_aux[:, 0]  # z^a_i - z^a_j per link
    oy = ay[receiver] - neighbour_aux[:, 1]
    d2 = ox * ox + oy * oy
    coeff_h = avoidance_gradient_coeff(d2, geometry.r_alpha_m, geometry.h_alpha_m)
    cx = np.bincount(receiver, weights=coeff_h * ox, minlength=n)
    cy = np.bincount(receiver, weights=coeff_h * oy, minlength=n)
    detection_sum = 0.0
    if law == "eq9":
        a_big = avoidance_of_squared(d2, geometry.r_alpha_m, geometry.R_alpha_m)
        detection_sum = np.bincount(receiver, weights=a_big, minlength=n)
    step = None
    traffic = intruders is not None and intruders.receiver.size > 0
    if traffic:
        bx, by, near = barrier_gradient(aux_position, intruders)
        cx, cy = cx + bx, cy + by
        if law == "eq9":  # the paper's u^o = 0 wherever c_i != 0 (Theorem 5.1's proof)
            detection_sum = detection_sum + near * sigma_h(geometry)
    uo_x, uo_y, ua_x, ua_y, avoiding = auxiliary_velocities(
        target[:, 0], target[:, 1], ax, ay, desired_position[:, 0], desired_position[:, 1],
        desired_velocity[:, 0], desired_velocity[:, 1], cx, cy, detection_sum,
        gains.kappa_o_m_s, gains.kappa_alpha_m_s, gains.gamma_m_s, gains.desired_speed_m_s,
        geometry.sigma, sigma_h(geometry), other_way_gradient(geometry), law,
    )
    if traffic:
        step = sidestep(aux_position, intruders, gains.desired_speed_m_s + gains.kappa_o_m_s, desired_velocity,
                        _pairs(cx, cy))
        if step.active.any():
            # eq. 12 is u^alpha = u^o - kappa^alpha n(dV/dz^alpha): a new u^o shifts u^alpha by as much
            sx, sy = sidestepped_tracking(uo_x, uo_y, cx, cy, step.velocity[:, 0], step.velocity[:, 1], step.active)
            ua_x, ua_y = ua_x + (sx - uo_x), ua_y + (sy - uo_y)
            uo_x, uo_y, avoiding = sx, sy, avoiding | step.active
    return AuxiliaryCommand(_pairs(uo_x, uo_y), _pairs(ua_x, ua_y), _pairs(cx, cy), avoiding, step)


def barrier_gradient(aux_position: np.ndarray, intruders: IntruderLinks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y) of sum_k dA(z^alpha_i, p_k, a_I, h_I)/dz^alpha_i over each row's barrier intruders
    (eq. 5 with a_I, h_I), and whether any of them is within h_I of the row."""
    n = aux_position.shape[0]
    rec = intruders.receiver
    ox = aux_position[rec, 0] - intruders.position_m[:, 0]
    oy = aux_position[rec, 1] - intruders.position_m[:, 1]
    coeff = avoidance_gradient_coeff(ox * ox + oy * oy, intruders.inner_m, intruders.outer_m) * intruders.barrier
    near = np.bincount(rec, weights=(coeff != 0.0).astype(float), minlength=n) > 0
    return (np.bincount(rec, weights=coeff * ox, minlength=n), np.bincount(rec, weights=coeff * oy, minlength=n),
            near)


# --- Heading control (eqs. 14-17, and the standoff law) ---------------------------------


def _shape(distance_m, r_phi_m):
    """s(D) = min{r^3, (D - r)^3 + r^3} / r^3 of eq. 15 (r = r_phi), and its slope ds/dD."""
    u = np.minimum(distance_m - r_phi_m, 0.0)  # only inside r_phi does s(D) vary
    r3 = r_phi_m * r_phi_m * r_phi_m
    return 1.0 + u * u * u / r3, 3.0 * u * u / r3


def _standoff_offset(distance_m, r_phi_m):
    """psi(D) of the standoff law and its slope dpsi/dD (docs/controller.md section 12): 0 from
    r_phi out, pi from r_phi/6 in, and between them pi S(x), S(x) = 3x^2 - 2x^3, x = (r_phi - D) /
    (5 r_phi / 6): continuous with its slope at both ends."""
    width = (1.0 - STANDOFF_INNER) * r_phi_m
    x = np.minimum(np.maximum((r_phi_m - distance_m) / width, 0.0), 1.0)
    return np.pi * x * x * (3.0 - 2.0 * x), -6.0 * np.pi * x * (1.0 - x) / width


def aux_heading(position: np.ndarray, aux_position: np.ndarray, r_phi_m: np.ndarray,
                heading_law: str = "eq15") -> np.ndarray:
    """phi^alpha_i of eq. 15, or of the standoff law: theta + psi(D) (docs/controller.md section 12)."""
    rx = aux_position[:, 0] - position[:, 0]
    ry = aux_position[:, 1] - position[:, 1]
    theta, distance = np.arctan2(ry, rx), np.hypot(rx, ry)
    if heading_law == "standoff":
        return wrap_pi(theta + _standoff_offset(distance, r_phi_m)[0])
    return theta * _shape(distance, r_phi_m)[0]


def turn_rate(x, y, heading_rad, aux_x, aux_y, aux_vx, aux_vy, speed_m_s, r_phi_m, k_heading_rad_s,
              turn_rate_limit_rad_s, standoff):
    """(omega saturated to +-omega-bar, omega of eq. 14, phi^alpha, wrap(phi^alpha - phi)), row-wise,
    with the exact phi^alpha-dot for an aircraft at ``speed_m_s``: of eq. 15 (eqs. 16-17), or of
    the standoff law where ``standoff`` (``heading_law == "standoff"``, docs/controller.md section 12)."""
    rx = aux_x - x
    ry = aux_y - y
    rdx = aux_vx - speed_m_s * np.cos(heading_rad)  # x-tilde-dot
    rdy = aux_vy - speed_m_s * np.sin(heading_rad)
    distance = np.hypot(rx, ry)
    safe_d = np.maximum(distance, _D_EPS_M)  # at D = 0: theta = 0 and both rates vanish

    theta = np.arctan2(ry, rx)
    theta_dot = (rx * rdy - ry * rdx) / (safe_d * safe_d)  # eq. 16
    d_dot = (rx * rdx + ry * rdy) / safe_d
    if standoff:
        offset, offset_slope = _standoff_offset(distance, r_phi_m)
        phi_alpha = wrapped_pi(theta + offset)
        phi_alpha_dot = theta_dot + offset_slope * d_dot
    else:
        shape, shape_slope = _shape(distance, r_phi_m)
        shape_dot = shape_slope * d_dot
        phi_alpha = theta * shape  # eq. 15
        phi_alpha_dot = theta_dot * shape + theta * shape_dot  # eq. 17 (eq. 16 where u = 0)
    error = wrapped_pi(phi_alpha - heading_rad)
    omega = k_heading_rad_s * error / (1.0 + np.abs(error)) + phi_alpha_dot  # eq. 14
    limit = turn_rate_limit_rad_s
    return np.minimum(np.maximum(omega, -limit), limit), omega, phi_alpha, error


class HeadingCommand(NamedTuple):
    turn_rate_rad_s: np.ndarray  # omega_i after saturation, CCW positive, (N,)
    unsaturated_turn_rate_rad_s: np.ndarray  # omega_i of eq. 14 before saturation
    aux_heading_rad: np.ndarray  # phi^alpha_i of eq. 15
    heading_error_rad: np.ndarray  # wrap(phi^alpha_i - phi_i)


def heading_command(
    position: np.ndarray,
    heading_rad: np.ndarray,
    aux_position: np.ndarray,
    aux_velocity: np.ndarray,
    gains: ControlGains,
    ground_speed_m_s: np.ndarray | None = None,
    heading_law: str = "eq15",
) -> HeadingCommand:
    """omega_i of eq. 14 with the exact phi^alpha-dot of eqs. 16-17 (or of the standoff law,
    ``heading_law = "standoff"``), saturated to +-omega-bar.

    ``heading_rad`` is the course; the aircraft moves along it at ``ground_speed_m_s``, the
    paper's constant v (``gains.speed_m_s``) when not given: in wind an aircraft's ground speed
    varies with its course, and phi^alpha-dot must use the one it has."""
    if heading_law not in HEADING_LAWS:
        raise ValueError(f"heading_law must be one of {HEADING_LAWS}, got {heading_law!r}")
    v = gains.speed_m_s if ground_speed_m_s is None else ground_speed_m_s
    return HeadingCommand(*turn_rate(
        position[:, 0], position[:, 1], heading_rad, aux_position[:, 0], aux_position[:, 1],
        aux_velocity[:, 0], aux_velocity[:, 1], v, gains.r_phi_m, gains.k_heading_rad_s,
        gains.turn_rate_limit_rad_s, heading_law == "standoff",
    ))


# --- Initialisation (Remark 4.1) ---------------------------------------------------------


def initial_aux_position(
    position: np.ndarray, heading_rad: np.ndarray, gains: ControlGains, heading_law: str = "eq15"
) -> tuple[np.ndarray, np.ndarray]:
    """z^alpha_i(0) per Remark 4.1, so that phi^alpha_i(0) = phi_i(0).

    Placed at D0 = min(r_B, r_phi) in direction theta0 = phi(0) / s(D0) under eq. 15, theta0 =
    phi(0) - psi(D0) under the standoff law. Returns the positions and a boolean per row telling
    whether phi^alpha(0) = phi(0) was reachable: always under the standoff law, where |theta0| <= pi
    under eq. 15; where it is not, theta0 is clipped to +-pi and the heading loop absorbs the rest.
    """
    d0 = np.minimum(gains.r_b_m, gains.r_phi_m)
    if heading_law == "standoff":
        theta0 = wrap_pi(heading_rad - _standoff_offset(d0, gains.r_phi_m)[0])
    else:
        theta0 = wrap_pi(heading_rad) / _shape(d0, gains.r_phi_m)[0]
    exact = np.abs(theta0) <= np.pi
    theta0 = np.clip(theta0, -np.pi, np.pi)
    aux = position + d0[:, None] * np.stack((np.cos(theta0), np.sin(theta0)), axis=1)
    return aux, exact


# --- One controller step -----------------------------------------------------------------


class ControlOutput(NamedTuple):
    turn_rate_rad_s: np.ndarray  # saturated omega, (N,)
    target_velocity: np.ndarray  # u^o, (N, 2)
    aux_velocity: np.ndarray  # u^alpha, (N, 2)
    avoiding: np.ndarray  # (N,) bool
    heading: HeadingCommand
    sidestep: Sidestep | None = None  # against intruders outside Theorem 13.1's condition (core.intruders)


def control_step(
    position: np.ndarray,
    heading_rad: np.ndarray,
    target: np.ndarray,
    aux_position: np.ndarray,
    desired_position: np.ndarray,
    desired_velocity: np.ndarray,
    receiver: np.ndarray,
    neighbour_aux: np.ndarray,
    gains: ControlGains,
    geometry: SwarmGeometry,
    law: str = "eq23",
    ground_speed_m_s: np.ndarray | None = None,
    heading_law: str = "eq15",
    intruders: IntruderLinks | None = None,
) -> ControlOutput:
    """Auxiliary command then heading command: everything a vehicle computes in one tick
    (``ground_speed_m_s`` and ``heading_law`` as ``heading_command`` takes them, ``intruders``
    as ``auxiliary_command``)."""
    aux = auxiliary_command(
        target, aux_position, desired_position, desired_velocity,
        receiver, neighbour_aux, gains, geometry, law, intruders,
    )
    heading = heading_command(position, heading_rad, aux_position, aux.aux_velocity, gains, ground_speed_m_s,
                              heading_law)
    return ControlOutput(
        heading.turn_rate_rad_s, aux.target_velocity, aux.aux_velocity, aux.avoiding, heading, aux.sidestep
    )


def advance_auxiliary(
    target: np.ndarray, aux_position: np.ndarray, output: ControlOutput, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """z^o and z^alpha after ``dt_s``: a forward-Euler step of eqs. 9/23 and 12 with this
    tick's u^o and u^alpha (the agent between its ticks, the batch simulator between steps)."""
    return euler_step(target, output.target_velocity, dt_s), euler_step(aux_position, output.aux_velocity, dt_s)


def euler_step(z, velocity, dt_s):
    """z + velocity dt: the forward-Euler step of eqs. 9/23 and 12, for floats or arrays."""
    return z + velocity * dt_s
