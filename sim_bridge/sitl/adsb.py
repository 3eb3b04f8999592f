"""Traffic on our SITL's ADS-B list, sent as ArduPlane sends its own (docs/mavlink.md "Traffic (ADS-B)").

A scenario's ``[[intruders]]`` fly their trajectories whatever the swarm does. As with ArduPilot's
simulated ADS-B receiver, each is heard once a second (its position, altitude and velocity of that
instant, every validity bit but SOURCE_UAT set, ``tslc`` 1 s, altitude as PRESSURE_QNH); as with
ArduPlane's list, those within ``LIST_RADIUS_M`` of the aircraft are kept for ``LIST_TIMEOUT_S``
after they were last heard and sent as ADSB_VEHICLE on the ADSB stream (``SRn_ADSB``, 5 Hz),
one vehicle a message, a pass through the list beginning at most once a second.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from sim_bridge.sitl.transport import mavlink
from swarm_agent.config.scenario import IntruderSpec
from swarm_agent.core.frames import GeoOrigin, enu_to_geodetic
from swarm_agent.core.trajectories import trajectory_from_dict

HEARD_PERIOD_S = 1.0  # the simulated receiver's burst period
STREAM_RATE_HZ = 5.0  # ArduPlane's SRn_ADSB default
PASS_PERIOD_S = 1.0  # a pass through the list begins at most this often
LIST_RADIUS_M = 10_000.0  # ADSB_LIST_RADIUS, ArduPlane's default
LIST_TIMEOUT_S = 5.0  # an entry not heard of for this long leaves the list
HEARD_FLAGS = 0x1FF  # every ADSB_FLAGS bit but SOURCE_UAT, as the simulated receiver sets them
HEARD_TSLC_S = 1
SQUAWK = 1200


def write_traffic_file(path: Path, intruders: Sequence[IntruderSpec]) -> None:
    """The scenario's intruders, for the SITL processes (``swarm-sitl --traffic``)."""
    path.write_text(json.dumps([{"icao_address": i.icao_address, "altitude_m": i.altitude_m,
                                 "emitter_type": i.emitter_type, "trajectory": dict(i.trajectory_table)}
                                for i in intruders]))


def read_traffic_file(path: str) -> tuple[IntruderSpec, ...]:
    return tuple(IntruderSpec(int(t["icao_address"]), trajectory_from_dict(t["trajectory"]), float(t["altitude_m"]),
                              int(t["emitter_type"]), t["trajectory"])
                 for t in json.loads(Path(path).read_text()))


@dataclass
class _Entry:
    traffic: IntruderSpec
    heard_s: float
    east_m: float
    north_m: float
    vel_east_m_s: float
    vel_north_m_s: float


class AdsbList:
    """One aircraft's ADS-B list and its ADSB stream."""

    def __init__(self, traffic: Sequence[IntruderSpec], origin: GeoOrigin) -> None:
        self.traffic = tuple(traffic)
        self.origin = origin
        self.entries: list[_Entry] = []
        self._next_heard_s = 0.0
        self.next_send_s = 0.0
        self._index = 0
        self._pass_start_s = -math.inf

    def messages(self, enc, now_s: float, own_east_north_m: tuple[float, float]) -> list:
        """The ADSB_VEHICLE messages due at ``now_s`` (simulated seconds since the mission start)."""
        if now_s >= self._next_heard_s:
            self._hear(now_s, own_east_north_m)
            self._next_heard_s = (math.floor(now_s / HEARD_PERIOD_S) + 1) * HEARD_PERIOD_S
        if now_s < self.next_send_s:
            return []
        self.next_send_s = (math.floor(now_s * STREAM_RATE_HZ) + 1) / STREAM_RATE_HZ
        if self._index >= len(self.entries):
            if now_s - self._pass_start_s < PASS_PERIOD_S - 1e-9 or not self.entries:
                return []
            self._index = 0
        if self._index == 0:
            self._pass_start_s = now_s
        entry = self.entries[self._index]
        self._index += 1
        return [self._message(enc, entry)]

    def next_due_s(self) -> float:
        return min(self._next_heard_s, self.next_send_s)

    def _hear(self, now_s: float, own: tuple[float, float]) -> None:
        """The receiver's burst: each intruder's state now; the list keeps those within its radius."""
        kept = {e.traffic.icao_address: e for e in self.entries if now_s - e.heard_s <= LIST_TIMEOUT_S}
        for t in self.traffic:
            east, north = (float(x) for x in t.trajectory.position(now_s))
            if math.hypot(east - own[0], north - own[1]) > LIST_RADIUS_M:
                kept.pop(t.icao_address, None)
                continue
            ve, vn = (float(x) for x in t.trajectory.velocity(now_s))
            kept[t.icao_address] = _Entry(t, now_s, east, north, ve, vn)
        self.entries = list(kept.values())
        self._index = min(self._index, len(self.entries))

    def _message(self, enc, e: _Entry):
        lat, lon, _ = enu_to_geodetic(e.east_m, e.north_m, 0.0, self.origin)
        heading_cdeg = round(math.degrees(math.atan2(e.vel_east_m_s, e.vel_north_m_s)) * 100.0) % 36000
        return enc.adsb_vehicle_encode(
            e.traffic.icao_address, round(lat * 1e7), round(lon * 1e7), mavlink.ADSB_ALTITUDE_TYPE_PRESSURE_QNH,
            round((self.origin.alt_m + e.traffic.altitude_m) * 1000.0), heading_cdeg,
            min(65535, round(math.hypot(e.vel_east_m_s, e.vel_north_m_s) * 100.0)), 0,
            f"SIM{e.traffic.icao_address % 10000:04d}".encode(), e.traffic.emitter_type, HEARD_TSLC_S, HEARD_FLAGS, SQUAWK)
