"""What the viewer's page draws, as data: the scene (once per connection) and a frame per update.

Pure: no sockets, clocks or files. Frames are built from a recorded run (``frame_from_record``)
or from what an observer heard on Zenoh (``frame_from_observations``); ``to_json`` gives the
one schema the page reads (units in the names; positions East-North metres in the swarm frame,
headings rad counter-clockwise from east, times simulated seconds from the run's t = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from sim_bridge.output.recording import RunRecord
from sim_bridge.sitl.truth import TruthState
from swarm_agent.core.neighbours import GHOST_STATUS
from swarm_agent.messages import PeerState, PeerStatus

FRAME_SCHEMA = 1
DEFAULT_RATE_HZ = 15.0  # frames a second pushed to the page, unless told otherwise


class FrameError(ValueError):
    """A frame or scene refused: ``field`` names what, ``value`` what it was."""

    def __init__(self, field: str, value, rule: str):
        super().__init__(f"{field}: {rule}, got {value!r}")
        self.field, self.value, self.rule = field, value, rule


def _finite(field: str, value: float) -> None:
    if not math.isfinite(value):
        raise FrameError(field, value, "must be finite")


def _finite_or_none(field: str, value: float | None) -> None:
    if value is not None:
        _finite(field, value)


@dataclass(frozen=True)
class Flags:
    """An aircraft's status as the page shows it: the first two from its agent's own state, the
    last two as an observer judges them (``observed_flags``)."""

    avoiding: bool = False
    not_commanding: bool = False
    stale: bool = False  # the last state is older than the agents' peer_stale_after_s
    ghost: bool = False  # stale, departed (no liveliness token) or flagging GHOST_STATUS


def observed_flags(status: PeerStatus | None, state_age_s: float | None, alive: bool, stale_after_s: float) -> Flags:
    """The neighbour table's rule (``swarm_agent/core/neighbours.py``) applied by an observer:
    ``state_age_s`` is the observer's swarm time less the state's ``time_s``; no state at all is
    stale."""
    stale = state_age_s is None or state_age_s > stale_after_s
    bits = PeerStatus.NOMINAL if status is None else status
    return Flags(avoiding=bool(bits & PeerStatus.AVOIDING), not_commanding=bool(bits & PeerStatus.NOT_COMMANDING),
                 stale=stale, ghost=stale or not alive or bool(bits & GHOST_STATUS))


@dataclass(frozen=True)
class AircraftFrame:
    id: int
    x_m: float
    y_m: float
    heading_rad: float
    sample_t_s: float  # when the position was sampled (truth or the agent's state), simulated s
    aux_x_m: float | None = None  # None: no auxiliary known (agent not heard, or not commanding)
    aux_y_m: float | None = None
    desired_x_m: float | None = None
    desired_y_m: float | None = None
    state_age_s: float | None = None  # live only: age of the agent's last state
    flags: Flags = Flags()

    def __post_init__(self):
        if self.id <= 0:
            raise FrameError("id", self.id, "a vehicle id is positive")
        for name in ("x_m", "y_m", "heading_rad", "sample_t_s"):
            _finite(name, getattr(self, name))
        for name in ("aux_x_m", "aux_y_m", "desired_x_m", "desired_y_m", "state_age_s"):
            _finite_or_none(name, getattr(self, name))
        if (self.aux_x_m is None) != (self.aux_y_m is None) or (self.desired_x_m is None) != (self.desired_y_m is None):
            raise FrameError("aux/desired", (self.aux_x_m, self.aux_y_m), "both coordinates or neither")


@dataclass(frozen=True)
class Separation:
    """The closest pair now and the bound it is held to (r for vehicles, r^α for auxiliaries)."""

    limit_m: float
    distance_m: float | None = None  # None: fewer than two known
    pair: tuple[int, int] | None = None

    @property
    def violated(self) -> bool:
        return self.distance_m is not None and self.distance_m < self.limit_m


@dataclass(frozen=True)
class Frame:
    t_s: float  # simulated time of the frame
    speedup: float | None  # simulated seconds per wall second (live: measured; replay: playback rate)
    aircraft: tuple[AircraftFrame, ...]
    links: tuple[tuple[int, int], ...]  # vehicle pairs (lower id first) within radio range R
    vehicles: Separation
    auxiliaries: Separation

    def __post_init__(self):
        _finite("t_s", self.t_s)
        _finite_or_none("speedup", self.speedup)
        ids = [a.id for a in self.aircraft]
        if len(set(ids)) != len(ids):
            raise FrameError("aircraft", ids, "each vehicle once")


@dataclass(frozen=True)
class Scene:
    """What does not change during a run: names, radii and the desired tracks."""

    name: str
    source: str  # "live" or "replay"
    ids: tuple[int, ...]
    r_m: float
    r_alpha_m: float
    R_m: float
    duration_s: float
    tracks_m: tuple[tuple[tuple[float, float], ...], ...]  # per vehicle (ids order), desired track points

    def __post_init__(self):
        if self.source not in ("live", "replay"):
            raise FrameError("source", self.source, "'live' or 'replay'")
        for name in ("r_m", "r_alpha_m", "R_m", "duration_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise FrameError(name, value, "must be finite and > 0")
        if len(self.tracks_m) != len(self.ids):
            raise FrameError("tracks_m", len(self.tracks_m), f"one track per vehicle ({len(self.ids)})")


# --- geometry ------------------------------------------------------------------------------


def closest_pair(ids: Sequence[int], points_m: np.ndarray) -> tuple[float | None, tuple[int, int] | None]:
    """The smallest distance between two of ``points_m`` ``(N, 2)`` and its pair of ids (lower
    first); rows with a NaN are left out."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    keep = np.flatnonzero(np.isfinite(points).all(axis=1))
    if len(keep) < 2:
        return None, None
    p = points[keep]
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    d[np.diag_indices(len(p))] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    a, b = sorted((int(ids[keep[i]]), int(ids[keep[j]])))
    return float(d[i, j]), (a, b)


def pairs_within(ids: Sequence[int], points_m: np.ndarray, range_m: float) -> tuple[tuple[int, int], ...]:
    """Every pair of ids (lower first, sorted) whose points are at most ``range_m`` apart."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    keep = np.flatnonzero(np.isfinite(points).all(axis=1))
    p = points[keep]
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    i, j = np.nonzero(np.triu(d <= range_m, k=1))
    return tuple(sorted(tuple(sorted((int(ids[keep[a]]), int(ids[keep[b]])))) for a, b in zip(i, j)))


def _opt(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def build_frame(t_s: float, speedup: float | None, aircraft: Sequence[AircraftFrame], scene: Scene) -> Frame:
    """The frame of ``aircraft``, with its links within R and its closest pairs."""
    ids = [a.id for a in aircraft]
    pos = np.array([(a.x_m, a.y_m) for a in aircraft], dtype=float).reshape(-1, 2)
    aux = np.array([(np.nan, np.nan) if a.aux_x_m is None else (a.aux_x_m, a.aux_y_m) for a in aircraft],
                   dtype=float).reshape(-1, 2)
    return Frame(t_s=float(t_s), speedup=speedup, aircraft=tuple(aircraft), links=pairs_within(ids, pos, scene.R_m),
                 vehicles=Separation(scene.r_m, *closest_pair(ids, pos)),
                 auxiliaries=Separation(scene.r_alpha_m, *closest_pair(ids, aux)))


# --- from a recorded run -------------------------------------------------------------------

TRACK_POINTS = 400  # points per desired track sent to the page


def _track_indices(n_samples: int) -> np.ndarray:
    return np.unique(np.linspace(0, n_samples - 1, min(n_samples, TRACK_POINTS)).round().astype(int))


def scene_from_record(record: RunRecord) -> Scene:
    """A recorded run's scene: radii from its params, tracks from its desired positions."""
    p = record.params
    index = _track_indices(len(record.t_s))
    tracks = tuple(tuple((float(x), float(y)) for x, y in record.desired_position_m[index, k]
                         if math.isfinite(x) and math.isfinite(y)) for k in range(len(record.ids)))
    duration = float(record.t_s[-1] - record.t_s[0]) if len(record.t_s) > 1 else 1.0
    return Scene(name=record.scenario, source="replay", ids=tuple(int(i) for i in record.ids), r_m=float(p["r_m"]),
                 r_alpha_m=float(p["r_alpha_m"]), R_m=float(p["R_m"]), duration_s=max(duration, 1e-3), tracks_m=tracks)


def sample_index(record: RunRecord, t_s: float) -> int:
    """The last sample at or before ``t_s`` (the first one before the run's start)."""
    return int(np.clip(np.searchsorted(record.t_s, t_s, side="right") - 1, 0, len(record.t_s) - 1))


def frame_from_record(record: RunRecord, k: int, scene: Scene, speedup: float | None) -> Frame:
    """Sample ``k`` of a recorded run. A recording holds no status bits: an aircraft without an
    auxiliary (its agent not yet commanding) is shown not commanding, nothing else is flagged."""
    t = float(record.t_s[k])
    out = []
    for n, vid in enumerate(record.ids):
        x, y = record.position_m[k, n]
        heading = record.heading_rad[k, n]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(heading)):
            continue
        ax, ay = (_opt(v) for v in record.aux_position_m[k, n])
        dx, dy = (_opt(v) for v in record.desired_position_m[k, n])
        if ax is None or ay is None:
            ax = ay = None
        if dx is None or dy is None:
            dx = dy = None
        out.append(AircraftFrame(id=int(vid), x_m=float(x), y_m=float(y), heading_rad=float(heading), sample_t_s=t,
                                 aux_x_m=ax, aux_y_m=ay, desired_x_m=dx, desired_y_m=dy,
                                 flags=Flags(not_commanding=ax is None)))
    return build_frame(t, speedup, out, scene)


# --- from what an observer heard -----------------------------------------------------------


@dataclass(frozen=True)
class Observation:
    """One aircraft as heard on Zenoh: its latest ground truth and its agent's latest state."""

    truth: TruthState | None
    state: PeerState | None
    alive: bool


def observer_time_s(observations: Mapping[int, Observation], epoch_unix_s: float) -> float | None:
    """The observer's simulated time: the newest truth, else the newest state."""
    truths = [o.truth.sim_time_s for o in observations.values() if o.truth is not None]
    if truths:
        return max(truths)
    states = [o.state.time_s - epoch_unix_s for o in observations.values() if o.state is not None]
    return max(states) if states else None


def frame_from_observations(observations: Mapping[int, Observation], desired_m: Mapping[int, tuple[float, float]],
                            epoch_unix_s: float, stale_after_s: float, scene: Scene,
                            speedup: float | None) -> Frame | None:
    """A live frame (None before anything was heard). Each aircraft is where its truth puts it,
    else where its agent's state does; its auxiliary is the state's unless the agent is not
    commanding (it then shares its own position); ``desired_m`` is z^d at the frame's time."""
    t = observer_time_s(observations, epoch_unix_s)
    if t is None:
        return None
    out = []
    for vid, o in sorted(observations.items()):
        state_t = None if o.state is None else o.state.time_s - epoch_unix_s
        age = None if state_t is None else max(0.0, t - state_t)
        flags = observed_flags(None if o.state is None else o.state.status, age, o.alive, stale_after_s)
        if o.truth is not None:
            x, y, heading, sample_t = o.truth.east_m, o.truth.north_m, o.truth.phi_ccw_from_east_rad, o.truth.sim_time_s
        elif o.state is not None:
            (x, y), heading, sample_t = o.state.position_m, o.state.heading_rad, state_t
        else:
            continue
        aux = None if o.state is None or flags.not_commanding else o.state.aux_position_m
        desired = desired_m.get(vid)
        out.append(AircraftFrame(
            id=vid, x_m=float(x), y_m=float(y), heading_rad=float(heading), sample_t_s=float(sample_t),
            aux_x_m=None if aux is None else float(aux[0]), aux_y_m=None if aux is None else float(aux[1]),
            desired_x_m=None if desired is None else float(desired[0]),
            desired_y_m=None if desired is None else float(desired[1]),
            state_age_s=age, flags=flags))
    return build_frame(t, speedup, out, scene)


# --- JSON ------------------------------------------------------------------------------------


def _r(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(value, digits)


def _separation_json(s: Separation) -> dict:
    return {"distance_m": _r(s.distance_m), "pair": None if s.pair is None else list(s.pair),
            "limit_m": _r(s.limit_m), "violated": s.violated}


def frame_json(frame: Frame) -> dict:
    """The frame message the page reads (``type`` ``"frame"``)."""
    return {
        "type": "frame", "schema": FRAME_SCHEMA, "t_s": _r(frame.t_s), "speedup": _r(frame.speedup, 2),
        "aircraft": [{
            "id": a.id, "x_m": _r(a.x_m), "y_m": _r(a.y_m), "heading_rad": _r(a.heading_rad, 4),
            "sample_t_s": _r(a.sample_t_s), "aux_x_m": _r(a.aux_x_m), "aux_y_m": _r(a.aux_y_m),
            "desired_x_m": _r(a.desired_x_m), "desired_y_m": _r(a.desired_y_m), "state_age_s": _r(a.state_age_s),
            "avoiding": a.flags.avoiding, "not_commanding": a.flags.not_commanding, "stale": a.flags.stale,
            "ghost": a.flags.ghost,
        } for a in frame.aircraft],
        "links": [list(pair) for pair in frame.links],
        "min_vehicle_distance": _separation_json(frame.vehicles),
        "min_aux_distance": _separation_json(frame.auxiliaries),
    }


def scene_json(scene: Scene) -> dict:
    """The scene message (``type`` ``"scene"``), sent once per connection."""
    return {"type": "scene", "schema": FRAME_SCHEMA, "name": scene.name, "source": scene.source,
            "ids": list(scene.ids), "r_m": scene.r_m, "r_alpha_m": scene.r_alpha_m, "R_m": scene.R_m,
            "duration_s": scene.duration_s,
            "tracks_m": [[[round(x, 2), round(y, 2)] for x, y in track] for track in scene.tracks_m]}
