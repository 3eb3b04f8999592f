"""Traffic outside the swarm: ADS-B tracks beside the peers (docs/mavlink.md "Traffic").

An intruder neither runs the controller nor shares an auxiliary: all the agent knows of it is
the autopilot's ADS-B reports. ``TrafficTable`` keeps one track per ICAO address, the latest
report of each, predicted forward at its reported velocity and dropped ``max_age_s`` after the
report's own time. A report is refused, and counted by reason, when it is not to be believed or
not to be avoided:

* ``traffic_member``: the address of a swarm member (our own ADS-B out, or a peer's): that
  aircraft is a peer, known from its own states, not a second neighbour;
* ``traffic_stale``: older than ``max_age_s`` already; ``traffic_old``: older than the report held;
* ``traffic_speed``: faster than ``max_speed_m_s``;
* ``traffic_altitude``: further than ``altitude_band_m`` above or below our own altitude;
* ``traffic_at_peer``: within ``peer_match_m`` of a peer's position under another address: a
  report that would put a stranger where a peer is, forged or a peer's unknown ADS-B out;
* ``traffic_full``: ``max_tracks`` nearer ones are held (a flood of addresses costs nothing but
  the count); a nearer new one takes the place of the furthest, counted ``traffic_evicted``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, NamedTuple

import numpy as np

from swarm_agent.config.errors import Violation, settings_from_dict
from swarm_agent.core.intruders import prediction_error_m, radii
from swarm_agent.core.params import SwarmGeometry
from swarm_agent.messages import TrafficReport


@dataclass(frozen=True)
class TrafficSettings:
    """A scenario's ``[traffic]`` table: which ADS-B traffic is kept, and for how long."""

    altitude_band_m: float = 150.0  # traffic further above or below the swarm's altitude is ignored
    max_age_s: float = 5.0  # a track not heard of for longer is dropped (ArduPilot's own list: 5 s)
    max_tracks: int = 25  # the nearest this many are kept (ArduPilot's ADSB_LIST_MAX default)
    max_speed_m_s: float = 350.0  # a report of faster traffic is not believed
    peer_match_m: float = 10.0  # traffic this close to a peer's position, not that peer's own address, is forged
    # the intruder rule (core.intruders, docs/controller.md section 13)
    safe_distance_m: float | None = None  # r_I, kept between an aircraft and an intruder; None: the swarm's r
    band_m: float | None = None  # h_I - a_I, where the barrier acts; None: the swarm's h^alpha - r^alpha
    max_accel_m_s2: float = 3.0  # an intruder's acceleration allowed for in its prediction (a rate-one turn at 60 m/s)
    report_age_s: float = 2.0  # the oldest report the prediction's margin allows for
    lookahead_s: float = 60.0  # a sidestep is against an intruder reaching its closest point within this

    def prediction_m(self) -> float:
        """The prediction's error allowed for in a_I (``core.intruders.prediction_error_m``)."""
        return prediction_error_m(self.max_accel_m_s2, self.report_age_s)

    def radii(self, geometry: SwarmGeometry, r_b_m) -> tuple[np.ndarray, np.ndarray]:
        """(a_I, h_I) per row of ``r_b_m`` for a swarm of ``geometry`` (``core.intruders.radii``)."""
        band = geometry.h_alpha_m - geometry.r_alpha_m if self.band_m is None else self.band_m
        return radii(self.safe_distance_for(geometry), r_b_m, self.prediction_m(), band)

    def safe_distance_for(self, geometry: SwarmGeometry) -> float:
        """r_I for a swarm of ``geometry``: ``safe_distance_m``, or the swarm's r."""
        return geometry.safe_distance_m if self.safe_distance_m is None else self.safe_distance_m

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "traffic") -> "TrafficSettings":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "traffic") -> list[Violation]:
        out = []
        for name in ("altitude_band_m", "max_age_s", "max_speed_m_s", "peer_match_m", "safe_distance_m", "band_m",
                     "report_age_s", "lookahead_s"):
            value = getattr(self, name)
            if value is None and name in ("safe_distance_m", "band_m"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                out.append(Violation("positive", f"{where}.{name}: must be a finite number > 0, got {value!r}"))
        value = self.max_accel_m_s2
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
            out.append(Violation("non_negative", f"{where}.max_accel_m_s2: must be a finite number >= 0, got {value!r}"))
        if isinstance(self.max_tracks, bool) or not isinstance(self.max_tracks, int) or not 1 <= self.max_tracks <= 1000:
            out.append(Violation("max_tracks", f"{where}.max_tracks: must be an integer in [1, 1000], got {self.max_tracks!r}"))
        return out


class IntruderView(NamedTuple):
    """The tracks held, predicted to one time: row k is one intruder."""

    icao_address: np.ndarray  # (N,) int
    position_m: np.ndarray  # (N, 2) East, North, at the time asked for
    velocity_en_m_s: np.ndarray  # (N, 2); 0 where the report gave none
    velocity_known: np.ndarray  # (N,) bool
    age_s: np.ndarray  # (N,) since the report's position


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


NO_INTRUDERS = IntruderView(*(_read_only(np.zeros(shape, dtype=dtype)) for shape, dtype in (
    (0, np.int64), ((0, 2), float), ((0, 2), float), (0, bool), (0, float))))  # shared: nothing may write it


class TrafficTable:
    def __init__(self, settings: TrafficSettings, member_addresses: Iterable[int] = ()):
        self.settings = settings
        self.member_addresses = frozenset(member_addresses)
        self.tracks: dict[int, TrafficReport] = {}
        self.dropped: dict[str, int] = {}

    def offer(self, report: TrafficReport, now_s: float, own_position_m: tuple[float, float],
              own_altitude_m: float | None = None,
              peer_positions_m: Mapping[int, tuple[float, float]] | None = None) -> str | None:
        """Keep ``report`` (None) or refuse it (its reason, counted). ``own_altitude_m`` above mean
        sea level; ``peer_positions_m``: vehicle id -> the peer's latest position."""
        reason = self._refusal(report, now_s, own_position_m, own_altitude_m, peer_positions_m or {})
        if reason is not None:
            self._count(reason)
            return reason
        self.tracks[report.icao_address] = report
        return None

    def _refusal(self, report, now_s, own_position_m, own_altitude_m, peer_positions_m) -> str | None:
        s = self.settings
        if report.icao_address in self.member_addresses:
            return "traffic_member"
        if not now_s - report.time_s <= s.max_age_s:
            return "traffic_stale"
        held = self.tracks.get(report.icao_address)
        if held is not None and report.time_s <= held.time_s:
            return "traffic_old"
        if report.velocity_en_m_s is not None and not math.hypot(*report.velocity_en_m_s) <= s.max_speed_m_s:
            return "traffic_speed"
        if (report.altitude_m is not None and own_altitude_m is not None
                and not abs(report.altitude_m - own_altitude_m) <= s.altitude_band_m):
            return "traffic_altitude"
        x, y = report.position_m
        if any(math.hypot(x - px, y - py) <= s.peer_match_m for px, py in peer_positions_m.values()):
            return "traffic_at_peer"
        if held is None and len(self.tracks) >= s.max_tracks:
            return self._make_room(report, now_s, own_position_m)
        return None

    def _make_room(self, report, now_s, own_position_m) -> str | None:
        """Refuse ``report`` if every track held is nearer; otherwise drop the furthest for it."""
        self.expire(now_s)
        if len(self.tracks) < self.settings.max_tracks:
            return None
        distance = {a: _distance(_predicted(t, now_s), own_position_m) for a, t in self.tracks.items()}
        furthest = max(distance, key=distance.__getitem__)
        if distance[furthest] <= _distance(_predicted(report, now_s), own_position_m):
            return "traffic_full"
        del self.tracks[furthest]
        self._count("traffic_evicted")
        return None

    def _count(self, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + 1

    def expire(self, now_s: float) -> None:
        """Drop the tracks whose latest report is older than ``max_age_s``."""
        for address in [a for a, t in self.tracks.items() if not now_s - t.time_s <= self.settings.max_age_s]:
            del self.tracks[address]

    def intruders(self, now_s: float) -> IntruderView:
        """Every track not yet expired, predicted to ``now_s`` at its reported velocity."""
        self.expire(now_s)
        if not self.tracks:  # an agent's every tick without traffic
            return NO_INTRUDERS
        tracks = sorted(self.tracks.values(), key=lambda t: t.icao_address)
        velocity = np.array([t.velocity_en_m_s or (0.0, 0.0) for t in tracks], dtype=float).reshape(-1, 2)
        age = np.array([now_s - t.time_s for t in tracks], dtype=float)
        position = np.array([t.position_m for t in tracks], dtype=float).reshape(-1, 2) + velocity * age[:, None]
        return IntruderView(np.array([t.icao_address for t in tracks], dtype=np.int64), position, velocity,
                            np.array([t.velocity_en_m_s is not None for t in tracks], dtype=bool), age)


def _predicted(report: TrafficReport, now_s: float) -> tuple[float, float]:
    vx, vy = report.velocity_en_m_s or (0.0, 0.0)
    dt = now_s - report.time_s
    return report.position_m[0] + vx * dt, report.position_m[1] + vy * dt


def _distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])
