"""Desired tracks z^d_i(t) with their exact derivatives (East-North metres, seconds).

Every track is a sum of terms (a line plus a circle gives the paper's looping tracks of
vehicles 5-8). ``DesiredTracks`` evaluates all vehicles at once, grouped by kind, so the batch
simulator pays a handful of array operations per step whatever N is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

from swarm_agent.messages import MAX_ABS_COORDINATE_M


class TrajectoryError(ValueError):
    """A trajectory specification breaks a rule; the message names the field."""


@dataclass(frozen=True)
class Line:
    """z(t) = start + velocity * t."""

    start_m: tuple[float, float]
    velocity_m_s: tuple[float, float]

    def max_speed_m_s(self) -> float:
        return math.hypot(*self.velocity_m_s)


@dataclass(frozen=True)
class Circle:
    """Loiter: z(t) = centre + radius (cos a, sin a), a = phase + direction * speed / radius * t.

    ``direction`` is +1 counter-clockwise, -1 clockwise (seen from above, East-North axes).
    """

    centre_m: tuple[float, float]
    radius_m: float
    speed_m_s: float
    direction: int = 1
    phase_rad: float = 0.0

    @property
    def angular_rate_rad_s(self) -> float:
        return self.direction * self.speed_m_s / self.radius_m

    def max_speed_m_s(self) -> float:
        return abs(self.speed_m_s)


@dataclass(frozen=True)
class Polyline:
    """Waypoints flown in order at constant speed, starting at the first one at t = 0.

    After the last waypoint the track either continues straight along the last leg
    (``loop = False``) or flies back to the first waypoint and repeats (``loop = True``).
    The velocity is discontinuous at the corners; the track itself is continuous.
    """

    waypoints_m: tuple[tuple[float, float], ...]
    speed_m_s: float
    loop: bool = False

    def max_speed_m_s(self) -> float:
        return abs(self.speed_m_s)

    def legs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(start points (L,2), unit directions (L,2), cumulative start distances (L+1,))."""
        pts = np.asarray(self.waypoints_m, dtype=float)
        if self.loop:
            pts = np.vstack((pts, pts[:1]))
        seg = np.diff(pts, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        cumulative = np.concatenate(([0.0], np.cumsum(length)))
        return pts[:-1], seg / length[:, None], cumulative


Term = Union[Line, Circle, Polyline]


@dataclass(frozen=True)
class Trajectory:
    """z^d(t) as a sum of terms."""

    terms: tuple[Term, ...]

    def max_speed_m_s(self) -> float:
        """An upper bound on |z^d-dot| for all t (triangle inequality; exact for one term)."""
        return sum(term.max_speed_m_s() for term in self.terms)

    def position(self, t_s: float) -> np.ndarray:
        return DesiredTracks([self]).evaluate(t_s)[0][0]

    def velocity(self, t_s: float) -> np.ndarray:
        return DesiredTracks([self]).evaluate(t_s)[1][0]


class DesiredTracks:
    """All vehicles' z^d(t), z^d-dot(t), evaluated together."""

    def __init__(self, trajectories: Sequence[Trajectory]):
        self.n = len(trajectories)
        line_owner, line_start, line_vel = [], [], []
        circ_owner, circ_centre, circ_radius, circ_rate, circ_phase = [], [], [], [], []
        polylines: list[tuple[int, Polyline]] = []
        for row, trajectory in enumerate(trajectories):
            for term in trajectory.terms:
                if isinstance(term, Line):
                    line_owner.append(row)
                    line_start.append(term.start_m)
                    line_vel.append(term.velocity_m_s)
                elif isinstance(term, Circle):
                    circ_owner.append(row)
                    circ_centre.append(term.centre_m)
                    circ_radius.append(term.radius_m)
                    circ_rate.append(term.angular_rate_rad_s)
                    circ_phase.append(term.phase_rad)
                else:
                    polylines.append((row, term))
        self._line_owner = np.asarray(line_owner, dtype=np.intp)
        self._line_start = np.asarray(line_start, dtype=float).reshape(-1, 2)
        self._line_vel = np.asarray(line_vel, dtype=float).reshape(-1, 2)
        self._circ_owner = np.asarray(circ_owner, dtype=np.intp)
        self._circ_centre = np.asarray(circ_centre, dtype=float).reshape(-1, 2)
        self._circ_radius = np.asarray(circ_radius, dtype=float)
        self._circ_rate = np.asarray(circ_rate, dtype=float)
        self._circ_phase = np.asarray(circ_phase, dtype=float)
        self._poly = _PolylineArrays(polylines) if polylines else None
        # The common case of one line per vehicle and nothing else needs no scatter.
        self._lines_only = (
            not circ_owner
            and not polylines
            and np.array_equal(self._line_owner, np.arange(self.n))
        )
        # Nor does one term a vehicle, of any kinds: the terms' values, lines then polylines, taken in row order.
        owners = np.concatenate((self._line_owner, self._poly.owner if self._poly else np.empty(0, dtype=np.intp)))
        self._row_of_term = None
        if not circ_owner and np.array_equal(np.sort(owners), np.arange(self.n)):
            self._row_of_term = np.argsort(owners)

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(z^d(t) (N, 2), z^d-dot(t) (N, 2)); for an array of times (T,), (T, N, 2) each."""
        if isinstance(t_s, (int, float)):
            return self._evaluate(t_s, t_s, ())
        t_term = np.asarray(t_s, dtype=float)[:, None]
        return self._evaluate(t_term, t_term[:, :, None], (len(t_term),))

    def _evaluate(self, t_term, t_point, lead: tuple) -> tuple[np.ndarray, np.ndarray]:
        """At times ``t_term`` (T, 1) and ``t_point`` (T, 1, 1), or at one time with ``lead = ()``."""
        if self._lines_only:
            vel = np.empty(lead + (self.n, 2))
            vel[...] = self._line_vel
            return self._line_start + self._line_vel * t_point, vel
        if self._row_of_term is not None:
            return self._one_term_a_row(t_term, t_point, lead)
        pos = np.zeros(lead + (self.n, 2))
        vel = np.zeros_like(pos)

        def add(out, owner, values):  # the terms' sum, at every time
            np.add.at(out, (slice(None), owner) if lead else owner, values)

        if self._line_owner.size:
            add(pos, self._line_owner, self._line_start + self._line_vel * t_point)
            add(vel, self._line_owner, self._line_vel)
        if self._circ_owner.size:
            angle = self._circ_phase + self._circ_rate * t_term
            cos, sin = np.cos(angle), np.sin(angle)
            r = self._circ_radius
            add(pos, self._circ_owner, self._circ_centre + np.stack((r * cos, r * sin), -1))
            speed = r * self._circ_rate
            add(vel, self._circ_owner, np.stack((-speed * sin, speed * cos), -1))
        if self._poly is not None:
            p, v = self._poly.evaluate(t_term)
            add(pos, self._poly.owner, p)
            add(vel, self._poly.owner, v)
        return pos, vel

    def _one_term_a_row(self, t_term, t_point, lead: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``_evaluate`` where every vehicle flies one line or one polyline: (T, N, 2) each."""
        pos = [self._line_start + self._line_vel * t_point]
        vel = [np.broadcast_to(self._line_vel, lead + self._line_vel.shape)]
        if self._poly is not None:
            p, v = self._poly.evaluate(t_term)
            pos.append(p)
            vel.append(v)
        # + 0.0: the -0.0 a sum from zeros never gives
        return tuple(np.take(np.concatenate(parts, axis=-2), self._row_of_term, axis=-2) + 0.0 for parts in (pos, vel))


class _PolylineArrays:
    """Every polyline term's legs padded to the longest, so that all are evaluated at once."""

    def __init__(self, polylines: Sequence[tuple[int, Polyline]]):
        legs = [poly.legs() for _, poly in polylines]
        width = max(len(starts) for starts, _, _ in legs)
        p = len(polylines)
        self.owner = np.array([row for row, _ in polylines], dtype=np.intp)
        self.speed = np.array([poly.speed_m_s for _, poly in polylines], dtype=float)
        self.loop = np.array([poly.loop for _, poly in polylines], dtype=bool)
        self.last_leg = np.array([len(starts) - 1 for starts, _, _ in legs], dtype=np.intp)
        self.starts = np.zeros((p, width, 2))
        self.units = np.zeros((p, width, 2))
        self.cumulative = np.full((p, width + 1), np.inf)  # beyond a polyline's end: never reached
        for k, (starts, units, cumulative) in enumerate(legs):
            self.starts[k, :len(starts)] = starts
            self.units[k, :len(units)] = units
            self.cumulative[k, :len(cumulative)] = cumulative
        self.total = self.cumulative[np.arange(p), self.last_leg + 1]
        self._rows = np.arange(p)

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Points and velocities (P, 2) at a time ``t_s``, or (T, P, 2) at times of shape (T, 1).

        Over many times, a polyline on the same leg at the earliest and the latest of them is on
        it at every one (its path length grows with time, and a loop's does too while it does not
        come round to its start): its leg is found, and read, once."""
        raw = self.speed * np.maximum(t_s, 0.0)
        s = np.where(self.loop, np.fmod(raw, self.total), raw)
        if np.ndim(s) < 2:
            return self._on_legs(self._rows, s, self._leg(slice(None), s))
        t = np.reshape(t_s, -1)
        first, last = int(np.argmin(t)), int(np.argmax(t))
        ends = self._leg(slice(None), s[[first, last]])
        unwrapped = (s[last] >= s[first]) & (raw[last] - raw[first] < 0.5 * self.total)
        steady = (ends[0] == ends[1]) & (~self.loop | unwrapped)
        pos, vel = self._on_legs(self._rows, s, ends[0])
        vel = np.broadcast_to(vel, pos.shape).copy()
        moving = np.flatnonzero(~steady)
        if moving.size:
            s_moving = s[:, moving]
            pos[:, moving], vel[:, moving] = self._on_legs(moving, s_moving, self._leg(moving, s_moving))
        return pos, vel

    def _leg(self, rows, s):
        """The leg that each polyline of ``rows`` is on at path lengths ``s`` (..., its rows)."""
        return np.clip((self.cumulative[rows] <= s[..., None]).sum(axis=-1) - 1, 0, self.last_leg[rows])

    def _on_legs(self, rows, s, leg):
        """Points and velocities of the polylines ``rows`` at path lengths ``s`` along legs ``leg``
        (of the shape of ``s``, or one a polyline)."""
        unit = self.units[rows, leg]
        along = s - self.cumulative[rows, leg]
        return self.starts[rows, leg] + unit * along[..., None], unit * self.speed[rows, None]


# --- Parsing -------------------------------------------------------------------------------


# Positions beyond it are refused by every receiver of the peer state (messages.py); no speed,
# radius or phase comes near it.
MAX_ABS_VALUE = MAX_ABS_COORDINATE_M


def _vec2(spec: dict, key: str, where: str) -> tuple[float, float]:
    value = spec.get(key)
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(x, (int, float)) and abs(x) <= MAX_ABS_VALUE for x in value)
    ):
        raise TrajectoryError(f"{where}.{key}: must be two numbers [east, north] within {MAX_ABS_VALUE:g}, "
                              f"got {value!r}")
    return float(value[0]), float(value[1])


def _number(spec: dict, key: str, where: str, *, positive: bool = False, default=None) -> float:
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not abs(value) <= MAX_ABS_VALUE:
        raise TrajectoryError(f"{where}.{key}: must be a number within {MAX_ABS_VALUE:g}, got {value!r}")
    if positive and value <= 0:
        raise TrajectoryError(f"{where}.{key}: must be > 0, got {value!r}")
    return float(value)


_KEYS = {
    "line": {"kind", "start_m", "velocity_m_s"},
    "circle": {"kind", "centre_m", "radius_m", "speed_m_s", "direction", "phase_rad"},
    "polyline": {"kind", "waypoints_m", "speed_m_s", "loop"},
    "sum": {"kind", "terms"},
}


def trajectory_from_dict(spec: Any, where: str = "trajectory") -> Trajectory:
    """Parse ``{kind = "line" | "circle" | "polyline" | "sum", ...}`` into a Trajectory."""
    if not isinstance(spec, dict):
        raise TrajectoryError(f"{where}: must be a table, got {spec!r}")
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in _KEYS:
        raise TrajectoryError(f"{where}.kind: must be one of {sorted(_KEYS)}, got {kind!r}")
    unknown = set(spec) - _KEYS[kind]
    if unknown:
        raise TrajectoryError(f"{where}: unknown key(s) {sorted(unknown)} for kind {kind!r}")
    if kind == "sum":
        terms = spec.get("terms")
        if not isinstance(terms, list) or not terms:
            raise TrajectoryError(f"{where}.terms: must be a non-empty list of trajectories")
        parts: list[Term] = []
        for k, sub in enumerate(terms):
            parts.extend(trajectory_from_dict(sub, f"{where}.terms[{k}]").terms)
        return Trajectory(tuple(parts))
    return Trajectory((_term_from_dict(kind, spec, where),))


def _term_from_dict(kind: str, spec: dict, where: str) -> Term:
    if kind == "line":
        return Line(_vec2(spec, "start_m", where), _vec2(spec, "velocity_m_s", where))
    if kind == "circle":
        direction = spec.get("direction", "ccw")
        if direction not in ("ccw", "cw"):
            raise TrajectoryError(f"{where}.direction: must be \"ccw\" or \"cw\", got {direction!r}")
        return Circle(
            _vec2(spec, "centre_m", where),
            _number(spec, "radius_m", where, positive=True),
            _number(spec, "speed_m_s", where, positive=True),
            1 if direction == "ccw" else -1,
            _number(spec, "phase_rad", where, default=0.0),
        )
    waypoints = spec.get("waypoints_m")
    if not isinstance(waypoints, list) or len(waypoints) < 2:
        raise TrajectoryError(f"{where}.waypoints_m: needs at least two [east, north] points")
    points = tuple(
        _vec2({"p": p}, "p", f"{where}.waypoints_m[{k}]") for k, p in enumerate(waypoints)
    )
    loop = spec.get("loop", False)
    if not isinstance(loop, bool):
        raise TrajectoryError(f"{where}.loop: must be true or false, got {loop!r}")
    closed = points + points[:1] if loop else points
    for k in range(len(closed) - 1):
        if closed[k] == closed[k + 1]:
            raise TrajectoryError(f"{where}.waypoints_m[{k}]: repeats the next waypoint (zero-length leg)")
    return Polyline(points, _number(spec, "speed_m_s", where, positive=True), loop)
