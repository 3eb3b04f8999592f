"""The intruder rule: traffic that neither avoids nor shares an auxiliary (docs/controller.md section 13).

An intruder k is a point p_k moving at its reported velocity, at most w-bar. Two cases:

* **Barrier** (``IntruderLinks.barrier``): its velocity is known and at most the swarm's least
  kappa^alpha (``guarantee_speed_m_s``). A term A(z^alpha_i, p_k, a_I, h_I) joins V_i of eq. 13,
  so its gradient joins c_i: the tracking laws and eq. 12 then avoid it as they avoid a peer.
  Theorem 13.1 keeps every auxiliary outside a_I of it and the peers' auxiliaries outside r^alpha,
  as long as no cluster of auxiliaries is within h_I of two such intruders at once.
* **Sidestep**: faster, or without a velocity. In V_i it would break the peers' guarantee, so it
  stays out; the target z^o moves off the intruder's line instead (``sidestep``), less any part
  toward the threats, so that c . u^o <= 0 and Theorems 5.1 and 6.1 hold untouched. Nothing is
  guaranteed against it: the agent raises an alert.

a_I = r_I + r_B + the prediction's error, h_I = a_I + the band (``radii``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm_agent.config.errors import Violation

# The sidestep is against an intruder whose line passes within h_I of the auxiliary and which
# reaches its closest point within this many seconds, unless [traffic] lookahead_s says otherwise.
DEFAULT_LOOKAHEAD_S = 60.0


class IntruderLinks(NamedTuple):
    """The intruders each row avoids this step: link m is intruder ``position_m[m]`` for row ``receiver[m]``."""

    receiver: np.ndarray  # (M,) int
    position_m: np.ndarray  # (M, 2) predicted to now, East-North
    velocity_m_s: np.ndarray  # (M, 2) reported; 0 where the report gave none
    barrier: np.ndarray  # (M,) bool: in V_i (Theorem 13.1's speed condition holds); else sidestepped
    inner_m: np.ndarray  # (M,) a_I of the receiving row
    outer_m: np.ndarray  # (M,) h_I of the receiving row
    lookahead_s: float = DEFAULT_LOOKAHEAD_S

    @classmethod
    def none(cls) -> "IntruderLinks":
        empty = np.empty(0)
        return cls(np.empty(0, dtype=np.intp), np.empty((0, 2)), np.empty((0, 2)), np.empty(0, dtype=bool),
                   empty, empty)


def prediction_error_m(max_accel_m_s2: float, report_age_s: float) -> float:
    """How far an intruder accelerating at up to ``max_accel_m_s2`` can be from its report's
    straight-line prediction ``report_age_s`` after it: a t^2 / 2."""
    return 0.5 * max_accel_m_s2 * report_age_s * report_age_s


def radii(safe_distance_m: float, r_b_m: np.ndarray, prediction_m: float, band_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(a_I, h_I) per row: the aircraft kept ``safe_distance_m`` from the intruder is within r_B of
    its auxiliary, and the intruder within ``prediction_m`` of where it is predicted."""
    inner = safe_distance_m + np.asarray(r_b_m, dtype=float) + prediction_m
    return inner, inner + band_m


def guarantee_speed_m_s(kappa_alpha_m_s: np.ndarray) -> float:
    """Theorem 13.1's bound on an intruder's speed: the least kappa^alpha of the swarm's types."""
    return float(np.min(kappa_alpha_m_s))


def links(receiver, position_m, velocity_m_s, velocity_known, inner_m, outer_m, guarantee_speed,
          lookahead_s: float = DEFAULT_LOOKAHEAD_S) -> IntruderLinks:
    """``IntruderLinks`` with each link's case decided: a barrier where its velocity is known and at
    most ``guarantee_speed``; ``inner_m`` and ``outer_m`` per row, taken at each link's receiver."""
    receiver = np.asarray(receiver, dtype=np.intp)
    velocity = np.asarray(velocity_m_s, dtype=float).reshape(-1, 2)
    barrier = np.asarray(velocity_known, dtype=bool) & (np.hypot(velocity[:, 0], velocity[:, 1]) <= guarantee_speed)
    return IntruderLinks(receiver, np.asarray(position_m, dtype=float).reshape(-1, 2), velocity, barrier,
                         np.asarray(inner_m, dtype=float)[receiver], np.asarray(outer_m, dtype=float)[receiver],
                         lookahead_s)


class Sidestep(NamedTuple):
    """Each row's move off the line of the intruder that threatens it first."""

    velocity: np.ndarray  # (N, 2) the target's velocity while active, speed v^d + kappa^o
    active: np.ndarray  # (N,) bool
    link: np.ndarray  # (N,) the threatening link's index, -1 where none
    time_to_cpa_s: np.ndarray  # (N,) of that link; inf where none
    miss_m: np.ndarray  # (N,) its predicted distance at the closest point


def sidestep(aux: np.ndarray, intruders: IntruderLinks, speed_m_s: np.ndarray, own_velocity: np.ndarray,
             threat_gradient: np.ndarray) -> Sidestep:
    """For the links not in a barrier: the intruder threatens a row where it is within h_I of the
    row's auxiliary, or where, relative to the auxiliary moving at ``own_velocity`` (its desired
    track's), its line passes within h_I within ``lookahead_s``. Against its threat nearest in
    time, the target moves at ``speed_m_s`` in the direction, of ``SIDESTEP_DIRECTIONS``, whose
    velocity, less its part toward the threats c (``threat_gradient``, as the tracking law will
    take it off), leaves the largest distance at the closest point, with a preference for the
    auxiliary's side of the line and for clockwise round the intruder (``_best_direction``)."""
    n = aux.shape[0]
    velocity, active = np.zeros((n, 2)), np.zeros(n, dtype=bool)
    link, t_cpa, miss = np.full(n, -1, dtype=np.intp), np.full(n, np.inf), np.full(n, np.inf)
    candidates = np.flatnonzero(~intruders.barrier)
    if candidates.size == 0:
        return Sidestep(velocity, active, link, t_cpa, miss)
    rec = intruders.receiver[candidates]
    r = aux[rec] - intruders.position_m[candidates]  # from the intruder to the auxiliary
    q = intruders.velocity_m_s[candidates] - own_velocity[rec]  # the intruder's velocity relative to it
    to_cpa, at_cpa = _closest_point(r, q)
    distance = np.hypot(r[:, 0], r[:, 1])
    outer = intruders.outer_m[candidates]
    threat = (distance < outer) | ((at_cpa < outer) & (to_cpa > 0.0) & (to_cpa <= intruders.lookahead_s))
    if not threat.any():
        return Sidestep(velocity, active, link, t_cpa, miss)
    order = np.lexsort((to_cpa[threat], rec[threat]))
    rows, first = np.unique(rec[threat][order], return_index=True)
    pick = np.flatnonzero(threat)[order[first]]  # per row, its threat nearest in time
    k = candidates[pick]
    velocity[rows] = _best_direction(r[pick], intruders.velocity_m_s[k], q[pick], speed_m_s[rows],
                                     threat_gradient[rows])
    active[rows] = True
    link[rows] = k
    t_cpa[rows], miss[rows] = to_cpa[pick], at_cpa[pick]
    return Sidestep(velocity, active, link, t_cpa, miss)


# The sidestep's choice of directions: evenly spread, the first clockwise of the threat's line.
SIDESTEP_DIRECTIONS = 16
# Metres of distance at the closest point a direction is worth per m/s it moves away from the
# intruder's line: a preference for the side the auxiliary is on, against flipping between sides.
SIDE_PREFERENCE_S = 5.0
# ... and per m/s it moves clockwise round the intruder: where the peers leave only a way round
# it, always the same way round, as eq. 23 turns round a peer.
TURN_PREFERENCE_S = 1.0


def without_part_toward(ux, uy, cx, cy):
    """(u_x, u_y) less its part along c where it has one toward c: c . result <= 0, |result| <= |u|
    (the threats' gradient c points toward them, eq. 5)."""
    c2 = cx * cx + cy * cy
    toward = np.maximum(cx * ux + cy * uy, 0.0) / (c2 + (c2 == 0.0))
    return ux - toward * cx, uy - toward * cy


def _closest_point(r: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(time to, distance at) the closest point of a point ``r`` from us closing at ``q`` (..., 2):
    now, at |r|, where it does not close."""
    q2 = np.sum(q * q, axis=-1)
    closing = np.sum(r * q, axis=-1)  # > 0: q points from the intruder toward us
    ahead = (closing > 0.0) & (q2 > 0.0)
    to_cpa = np.where(ahead, closing / np.where(q2 > 0.0, q2, 1.0), 0.0)
    cross = r[..., 0] * q[..., 1] - r[..., 1] * q[..., 0]
    at_cpa = np.where(ahead, np.abs(cross) / np.sqrt(np.where(q2 > 0.0, q2, 1.0)), np.hypot(r[..., 0], r[..., 1]))
    return to_cpa, at_cpa


def _best_direction(r, w, q, speed, c) -> np.ndarray:
    """Per row, the candidate velocity (speed ``speed``, less its part along the threats ``c``)
    that leaves the intruder at ``r`` moving at ``w`` furthest at the closest point, with
    ``SIDE_PREFERENCE_S`` of its speed away from the intruder's relative line (``q``) and
    ``TURN_PREFERENCE_S`` of it clockwise round the intruder added to the score, so that near ties
    the choice keeps to one side and one way round and does not flip between them."""
    heading = np.arctan2(q[:, 1], q[:, 0]) - 0.5 * np.pi  # clockwise of the relative velocity first
    angles = heading[:, None] + 2.0 * np.pi * np.arange(SIDESTEP_DIRECTIONS) / SIDESTEP_DIRECTIONS
    ux, uy = without_part_toward(speed[:, None] * np.cos(angles), speed[:, None] * np.sin(angles),
                                 c[:, None, 0], c[:, None, 1])
    u = np.stack((ux, uy), axis=-1)
    _, at_cpa = _closest_point(r[:, None, :], w[:, None, :] - u)
    distance = np.maximum(np.hypot(r[:, 0], r[:, 1]), 1e-9)[:, None]
    round_clockwise = np.concatenate((r[:, 1:], -r[:, :1]), axis=1) / distance  # about the intruder, as eq. 23 turns
    score = (at_cpa + SIDE_PREFERENCE_S * np.sum(u * _away(r, q)[:, None, :], axis=-1)
             + TURN_PREFERENCE_S * np.sum(u * round_clockwise[:, None, :], axis=-1))
    best = np.argmax(score, axis=1)
    return u[np.arange(len(best)), best]


def _away(r, q) -> np.ndarray:
    """The unit vector away from the intruder's line relative to us where it closes (clockwise of
    ``q`` where we are on the line), straight away from it where it does not."""
    q2 = np.sum(q * q, axis=-1)
    closing = (np.sum(r * q, axis=-1) > 0.0) & (q2 > 0.0)
    along = np.sum(r * q, axis=-1) / np.where(q2 > 0.0, q2, 1.0)
    lateral = np.where(closing[:, None], r - along[:, None] * q, r)
    norm = np.hypot(lateral[:, 0], lateral[:, 1])
    clockwise = np.stack((q[:, 1], -q[:, 0]), axis=-1) / np.sqrt(np.where(q2 > 0.0, q2, 1.0))[:, None]
    return np.where((norm > 1e-9)[:, None], lateral / np.maximum(norm, 1e-9)[:, None], clockwise)


# --- What the agent tells a ground station -------------------------------------------------------

ALERT_REASONS = ("beyond_bound", "no_velocity", "inside_barrier", "two_intruders")


class IntruderAlert(NamedTuple):
    """An intruder the rule does not guarantee separation from, as the agent reports it (its
    state's INTRUDER_ALERT flag, its log, a STATUSTEXT to the autopilot and its statistics)."""

    icao_address: int
    reason: str  # one of ALERT_REASONS
    distance_m: float  # from our auxiliary to its predicted position
    time_to_cpa_s: float  # inf where it is not closing
    miss_m: float  # predicted distance at the closest point

    def text(self) -> str:
        """The STATUSTEXT (at most 50 characters)."""
        short = {"beyond_bound": "too fast", "no_velocity": "no velocity", "inside_barrier": "inside a_I",
                 "two_intruders": "2nd intruder"}[self.reason]
        cpa = "" if not math.isfinite(self.time_to_cpa_s) else f" cpa {self.time_to_cpa_s:.0f}s"
        return f"ADSB {self.icao_address:06X} {short} {self.distance_m:.0f}m{cpa}"[:50]


def alerts(icao_address: np.ndarray, intruders: IntruderLinks, step: Sidestep | None, aux: np.ndarray,
           velocity_known: np.ndarray, row: int = 0, tolerance_m: float = 0.0,
           reach_m: float = 0.0) -> list[IntruderAlert]:
    """For row ``row``: the intruder it sidesteps (``beyond_bound``, or ``no_velocity``); every
    barrier one its auxiliary is more than ``tolerance_m`` inside a_I of (``inside_barrier``:
    Theorem 13.1's premise broken, by a report that jumped or an intruder that appeared there;
    the tolerance is what one control period's step may overshoot, ``step_tolerance_m``); and,
    where two or more barrier intruders are within h_I + ``reach_m`` of the auxiliary, the second
    nearest (``two_intruders``: the theorem's one intruder per cluster may not hold; ``reach_m``,
    the radio's range, is as far as a neighbour of ours can be, not how far a cluster reaches,
    so this is a warning, not a test of the condition). ``icao_address`` and ``velocity_known``
    per link."""
    out = []
    if step is not None and step.active[row]:
        k = int(step.link[row])
        reason = "beyond_bound" if velocity_known[k] else "no_velocity"
        out.append(IntruderAlert(int(icao_address[k]), reason, _distance(aux[row], intruders.position_m[k]),
                                 float(step.time_to_cpa_s[row]), float(step.miss_m[row])))
    mine = np.flatnonzero((intruders.receiver == row) & intruders.barrier)
    for k in mine:
        d = _distance(aux[row], intruders.position_m[k])
        if d < intruders.inner_m[k] - tolerance_m:
            out.append(IntruderAlert(int(icao_address[k]), "inside_barrier", d, math.inf, d))
    if mine.size >= 2:
        d = np.hypot(*(intruders.position_m[mine] - aux[row]).T)
        near = mine[d < intruders.outer_m[mine] + reach_m]
        if near.size >= 2:
            k = near[np.argsort(d[d < intruders.outer_m[mine] + reach_m])[1]]
            dk = _distance(aux[row], intruders.position_m[k])
            out.append(IntruderAlert(int(icao_address[k]), "two_intruders", dk, math.inf, dk))
    return out


def step_tolerance_m(aux_speed_m_s: float, guarantee_speed: float, period_s: float) -> float:
    """How far one control period's Euler step may carry an auxiliary, and a barrier intruder
    towards it, past where the barrier would have stopped them (the ``aux_step`` of §10)."""
    return (aux_speed_m_s + guarantee_speed) * period_s


def _distance(a, b) -> float:
    return float(math.hypot(a[0] - b[0], a[1] - b[1]))


def check_speed_bound(max_speed_m_s: float, kappa_alpha_m_s: np.ndarray, where: str = "traffic") -> list[Violation]:
    """Warned of: traffic believed up to ``max_speed_m_s`` that Theorem 13.1 does not cover."""
    bound = guarantee_speed_m_s(kappa_alpha_m_s)
    if max_speed_m_s <= bound:
        return []
    return [Violation("intruder_speed_bound", (
        f"{where}.max_speed_m_s = {max_speed_m_s:g} m/s: Theorem 13.1 keeps an intruder out only up to the least "
        f"kappa_alpha of the vehicle types, {bound:g} m/s; faster traffic is sidestepped on a best effort and "
        "alerted, not guaranteed (docs/controller.md section 13)"), severity="warn")]
