"""Mission files from ground stations, read into ``MissionItem``s (``swarm_agent/core/missions.py``
says which items make a track and converts them).

* **QGroundControl ``.plan``** (JSON): ``fileType`` "Plan", ``version`` 1, ``mission.version``
  2 (what QGroundControl 4 writes; other versions are refused). ``mission.items`` are
  ``SimpleItem``s with ``command``, ``frame`` and ``params`` (seven: p1-p4, then latitude,
  longitude, altitude; QGroundControl writes ``null`` for an unset p1-p4). A ``ComplexItem``
  (survey, corridor scan, structure scan) is refused: its waypoints exist only once the ground
  station has generated them. ``plannedHomePosition`` is home, not a waypoint; ``geoFence`` and
  ``rallyPoints`` are not read.
* **Mission Planner ``.waypoints``** (also what MAVProxy's ``wp save`` writes): a ``QGC WPL 110``
  header, then one item a line, ``seq current frame command p1 p2 p3 p4 lat lon alt
  autocontinue`` separated by tabs (any whitespace is taken); sequence numbers 0, 1, 2, ... in
  order; line 0 (seq 0) is home and is left out.

The format is told by the content (the ``QGC WPL`` header, else JSON), not by the file's name.
Every error is a ``MissionError`` naming the file, the line or item, and the rule.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from swarm_agent.core.frames import GeoOrigin
from swarm_agent.core.missions import MissionError, MissionItem, MissionViolation, refuse, track_from_items
from swarm_agent.core.trajectories import Trajectory

WAYPOINTS_HEADER = "QGC WPL 110"
PLAN_VERSION = 1
PLAN_MISSION_VERSION = 2
_WAYPOINTS_FIELDS = 12


def read_mission(path: str | Path) -> list[MissionItem]:
    """The mission items of a ``.plan`` or ``.waypoints`` file, home left out."""
    source = str(path)
    if not Path(path).is_file():  # a directory, a device (/dev/zero would never end) or nothing
        raise refuse(source, "file", "mission_file", "not a regular file")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:  # ValueError: not UTF-8, a NUL in the path
        raise refuse(source, "file", "mission_file", str(exc)) from None
    if text.lstrip().startswith("QGC WPL"):
        return waypoints_items(text, source)
    return plan_items(text, source)


def mission_track(path: str | Path, origin: GeoOrigin, speed_m_s: float, loop: bool) -> Trajectory:
    """A mission file's waypoints as a track about ``origin`` (``core.missions.track_from_items``)."""
    return track_from_items(read_mission(path), origin, speed_m_s, loop, str(path))


def waypoints_items(text: str, source: str) -> list[MissionItem]:
    """A Mission Planner ``.waypoints`` text's items after home (line 0)."""
    lines = text.splitlines()
    header = lines[0].strip() if lines else ""
    if header != WAYPOINTS_HEADER:
        raise refuse(source, "line 1", "waypoints_version", f"header {header!r}: only {WAYPOINTS_HEADER!r} is read")
    items: list[MissionItem] = []
    problems: list[MissionViolation] = []
    expected_seq = 0
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"line {number}"
        fields = line.split()
        values = [_float(f) for f in fields]
        if len(fields) != _WAYPOINTS_FIELDS or any(v is None for v in values):
            problems.append(MissionViolation(
                "waypoints_line", f"{where}: needs {_WAYPOINTS_FIELDS} numbers (seq current frame command p1 p2 p3 p4 "
                                  f"lat lon alt autocontinue), got {line.strip()!r}", item=where))
            expected_seq += 1  # it holds its place: the next line is not out of sequence for it
            continue
        seq, frame, command = (_int(values[0]), _int(values[2]), _int(values[3]))
        if seq != expected_seq:
            problems.append(MissionViolation(
                "waypoints_sequence", f"{where}: seq {fields[0]}, expected {expected_seq} (items in order from 0, "
                                      f"home first)", item=where))
            continue
        expected_seq += 1
        if seq == 0:
            continue  # home
        items.append(MissionItem(seq, frame, command, tuple(values[4:8]), values[8], values[9], values[10], where))
    if problems:
        raise MissionError(problems, source)
    if expected_seq == 0:
        raise refuse(source, "file", "mission_empty", "no item, not even home (line 0)")
    return items


def _float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _int(value: float) -> int:
    return int(value) if math.isfinite(value) and value.is_integer() else -1


def plan_items(text: str, source: str) -> list[MissionItem]:
    """A QGroundControl ``.plan`` text's ``mission.items`` (``SimpleItem``s only)."""
    try:
        plan = json.loads(text)
    except ValueError as exc:
        raise refuse(source, "file", "mission_format", f"neither a '{WAYPOINTS_HEADER}' file nor JSON: {exc}") from None
    if not isinstance(plan, dict) or plan.get("fileType") != "Plan":
        raise refuse(source, "fileType", "plan_version", "a .plan has \"fileType\": \"Plan\"")
    _require_version(plan, PLAN_VERSION, source, "version", "version")
    mission = plan.get("mission")
    if not isinstance(mission, dict):
        raise refuse(source, "mission", "plan_mission", "a .plan needs a \"mission\" object")
    _require_version(mission, PLAN_MISSION_VERSION, source, "mission.version", "mission version")
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise refuse(source, "mission.items", "plan_mission", "must be a list of items")
    items: list[MissionItem] = []
    problems: list[MissionViolation] = []
    for k, raw in enumerate(raw_items):
        where = f"mission.items[{k}]"
        item = _plan_item(raw, where, k + 1)
        if isinstance(item, MissionViolation):
            problems.append(item)
        else:
            items.append(item)
    if problems:
        raise MissionError(problems, source)
    return items


def _require_version(table: dict, version: int, source: str, key: str, label: str) -> None:
    """``table``'s ``"version"`` is ``version``, the only one read; else refused, at ``key``."""
    if table.get("version") != version:
        raise refuse(source, key, "plan_version", f"{label} {table.get('version')!r}: only version {version} is read")


def _plan_item(raw, where: str, seq: int) -> MissionItem | MissionViolation:
    def broken(rule: str, message: str) -> MissionViolation:
        return MissionViolation(rule, f"{where}: {message}", item=where)

    if not isinstance(raw, dict):
        return broken("plan_item", "must be an object")
    kind = raw.get("type")
    if kind == "ComplexItem":
        return broken("plan_complex_item", f"ComplexItem {raw.get('complexItemType', '?')!r}: its waypoints exist "
                                           f"only once a ground station generates them; save the plan's generated "
                                           f"waypoints instead (e.g. as .waypoints)")
    if kind != "SimpleItem":
        return broken("plan_item", f"type {kind!r}: only SimpleItem is read")
    command, frame, params = raw.get("command"), raw.get("frame"), raw.get("params")
    if not (isinstance(command, int) and not isinstance(command, bool)
            and isinstance(frame, int) and not isinstance(frame, bool)):
        return broken("plan_item", f"command and frame must be integers, got {command!r}, {frame!r}")
    if not (isinstance(params, list) and len(params) == 7
            and all(p is None or (isinstance(p, (int, float)) and not isinstance(p, bool)) for p in params)):
        return broken("plan_item", f"params must be seven numbers or null (p1-p4, latitude, longitude, altitude), "
                                   f"got {params!r}")
    if any(p is None for p in params[4:7]):
        return broken("plan_item", f"params[4:7] (latitude, longitude, altitude) must be numbers, got {params[4:7]!r}")
    p1_4 = tuple(math.nan if p is None else float(p) for p in params[:4])
    return MissionItem(seq, frame, command, p1_4, float(params[4]), float(params[5]), float(params[6]), where)
