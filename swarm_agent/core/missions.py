"""Ground-station missions as desired tracks: which items a track is made of, and the
conversion of their geodetic waypoints to a ``Polyline`` in the swarm frame.

A mission is a list of MAVLink mission items (``MissionItem``: the fields of MISSION_ITEM_INT,
with latitude and longitude in degrees), wherever it came from: a QGroundControl ``.plan``, a
Mission Planner ``.waypoints`` file (``swarm_agent/config/missions.py``) or the autopilot's own,
downloaded over the mission protocol (``swarm_agent/transport/mavlink_link.py``). The rules:

* home is not a waypoint of the track: item 0 of a ``.waypoints`` file or of an autopilot's
  mission (ArduPilot's home) and a ``.plan``'s ``plannedHomePosition`` are left out by their
  readers before ``track_from_items``;
* every other item must be MAV_CMD_NAV_WAYPOINT (16) in a global frame (``GLOBAL_FRAMES``).
  Any other command is refused, naming it: take-off, landing, loiters, returns and DO_* items
  (speed changes, jumps) each change the path or the speed of a constant-speed track, and a
  track that left them out would not be the one the ground station shows;
* a waypoint at latitude = longitude = 0 is refused (ArduPilot reads it as "where the aircraft
  is"), and so is one outside [-90, 90] x [-180, 180];
* altitude and the waypoint parameters (hold time, acceptance radius, pass radius, yaw) are not
  used: the agent holds ``[agent] altitude_m`` and flies the track at its ``speed_m_s``;
* the waypoints then pass the checks of every polyline (``trajectory_from_dict``: at least two,
  no zero-length leg, within the swarm frame's bound).

East and north are those of each waypoint at the origin's altitude (``frames.geodetic_to_enu``,
exact WGS-84).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.core.frames import GeoOrigin, geodetic_to_enu
from swarm_agent.core.trajectories import Trajectory, TrajectoryError, trajectory_from_dict

NAV_WAYPOINT = 16  # MAV_CMD_NAV_WAYPOINT
# MAV_FRAME_GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT(_INT):
# latitude and longitude in every one of them; only the altitude's reference differs
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})

# names for the commands a ground station puts in a mission, for the refusals (MAV_CMD)
COMMAND_NAMES = {
    16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF", 30: "NAV_CONTINUE_AND_CHANGE_ALT",
    31: "NAV_LOITER_TO_ALT", 82: "NAV_SPLINE_WAYPOINT", 84: "NAV_VTOL_TAKEOFF", 85: "NAV_VTOL_LAND",
    93: "NAV_DELAY", 112: "CONDITION_DELAY", 114: "CONDITION_DISTANCE", 177: "DO_JUMP",
    178: "DO_CHANGE_SPEED", 179: "DO_SET_HOME", 183: "DO_SET_SERVO", 189: "DO_LAND_START",
    201: "DO_SET_ROI", 206: "DO_SET_CAM_TRIGG_DIST", 2000: "IMAGE_START_CAPTURE",
}


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(command, f"command {command}")


@dataclass(frozen=True)
class MissionItem:
    """One mission item: MISSION_ITEM_INT's fields, latitude and longitude in degrees.

    ``where`` says where it was read ("line 3", "mission.items[1]", "item 2") for the errors."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    where: str


@dataclass(frozen=True)
class MissionViolation(Violation):
    """A broken rule of one mission item: ``item`` names it (a line, an index, a sequence number)."""

    item: str = ""


class MissionError(ConfigError):
    """A mission refused: ``source`` is its file (or the autopilot it came from), ``violations``
    are ``MissionViolation``s, each with its item and rule."""


def refuse(source: str, item: str, rule: str, message: str) -> MissionError:
    return MissionError([MissionViolation(rule, f"{item}: {message}", item=item)], source)


def item_violations(item: MissionItem) -> list[MissionViolation]:
    """What makes ``item`` no waypoint of a track (empty when it is one)."""

    def broken(rule: str, message: str) -> MissionViolation:
        return MissionViolation(rule, f"{item.where}: {message}", item=item.where)

    if item.command != NAV_WAYPOINT:
        return [broken("mission_command", f"{command_name(item.command)} ({item.command}): a track is made of "
                                          f"NAV_WAYPOINT (16) items only")]
    if item.frame not in GLOBAL_FRAMES:
        return [broken("mission_frame", f"frame {item.frame}: a waypoint must be in a global frame "
                                        f"(one of {sorted(GLOBAL_FRAMES)})")]
    lat, lon = item.lat_deg, item.lon_deg
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        return [broken("mission_position", f"latitude {lat!r}, longitude {lon!r}: must be within [-90, 90] "
                                           f"and [-180, 180]")]
    if lat == 0 and lon == 0:
        return [broken("mission_position", "latitude = longitude = 0: ArduPilot reads it as the aircraft's "
                                           "position, not a place")]
    return []


def track_from_items(items: Sequence[MissionItem], origin: GeoOrigin, speed_m_s: float, loop: bool,
                     source: str) -> Trajectory:
    """The waypoints of ``items`` (home already left out) as a ``Polyline`` at ``speed_m_s``,
    starting at the first at t = 0; MissionError listing every item that breaks a rule, or the
    track's own rule (``trajectory_from_dict``'s) that the waypoints break."""
    problems = [v for item in items for v in item_violations(item)]
    if problems:
        raise MissionError(problems, source)
    if not items:
        raise refuse(source, "mission", "mission_empty", "no waypoint besides home")
    waypoints = []
    for item in items:
        east, north, _ = geodetic_to_enu(item.lat_deg, item.lon_deg, origin.alt_m, origin)
        waypoints.append([east, north])
    try:
        return trajectory_from_dict({"kind": "polyline", "waypoints_m": waypoints, "speed_m_s": speed_m_s,
                                     "loop": loop}, "track")
    except TrajectoryError as exc:
        # the polyline names track.waypoints_m[k]: say which mission item that is
        text = str(exc)
        for k, item in enumerate(items):
            text = text.replace(f"track.waypoints_m[{k}]", f"waypoint {k} ({item.where})")
        raise refuse(source, "mission", "trajectory", text.replace("track.waypoints_m", "waypoints")
                     .replace("track.", "")) from None
