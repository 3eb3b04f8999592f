"""Scenario files (TOML): the swarm, its aircraft, their desired tracks; validated on load.

A vehicle's trajectory is a track (``core/trajectories.py``), or a ground station's mission:
``{ mission = "tracks/v1.plan", speed_m_s = 14.0, loop = true }`` (a ``.plan`` or ``.waypoints``
file, its path relative to the scenario file that names it; ``config/missions.py``), or
``{ mission = "autopilot", speed_m_s = 14.0 }``: the mission the agent downloads from its
autopilot at start-up (``AutopilotMission``; the track is then known only to the agent, so the
vehicle needs ``initial_position_m`` and batch and swarm runs refuse it, ``require_file_tracks``).

A scenario is refused with every problem listed, each naming its field and the rule it breaks
(``ConfigError``). Sections other programs own (``radio`` for the simulators, ``agent`` for
the daemon, ``sitl`` for swarm runs, ``batch`` and ``margins`` for the batch simulator) are kept raw in ``Scenario.sections`` and parsed by their owners.
"""

from __future__ import annotations

import copy
import math
import os
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from swarm_agent.config.errors import ConfigError, Violation, split
from swarm_agent.config.missions import mission_track
from swarm_agent.core.control import TRACKING_LAWS
from swarm_agent.core.frames import CMAC, GeoOrigin
from swarm_agent.core.missions import MissionError, MissionViolation
from swarm_agent.core.params import (
    HEADING_LAWS,
    VEHICLE_FIELDS,
    ControlGains,
    SwarmGeometry,
    VehicleParams,
    check_geometry,
    check_vehicle,
)
from swarm_agent.core.trajectories import DesiredTracks, Trajectory, TrajectoryError, trajectory_from_dict
from swarm_agent.messages import MAX_ABS_COORDINATE_M, MAX_ICAO_ADDRESS, MAX_VEHICLE_ID

OWNED_SECTIONS = ("radio", "agent", "sitl", "batch", "margins", "silence", "security", "traffic")
_TOP_KEYS = {"scenario", "swarm", "origin", "vehicle_types", "vehicles", "intruders", *OWNED_SECTIONS}
_INTRUDER_KEYS = {"icao_address", "trajectory", "altitude_m", "emitter_type"}
MAX_EMITTER_TYPE = 19  # ADSB_EMITTER_TYPE: 0 no information ... 19 point obstacle
_SCENARIO_KEYS = {"name", "description", "duration_s", "step_s", "law", "heading_law"}
_SWARM_KEYS = {"comm_range_m", "safe_distance_m", "r_alpha_m", "R_alpha_m", "h_alpha_m", "sigma"}
_VEHICLE_KEYS = {"id", "type", "trajectory", "initial_position_m", "initial_heading_rad", "icao_address",
                 *VEHICLE_FIELDS}

# Ids travel in the peer-state message as uint32; flying vehicles also need a MAVLink system id
# (1..255), which the agent takes from its own configuration.

AUTOPILOT_MISSION = "autopilot"  # trajectory.mission: the autopilot's own, downloaded by the agent
_MISSION_KEYS = {"mission", "speed_m_s", "loop"}


@dataclass(frozen=True)
class AutopilotMission:
    """``trajectory = { mission = "autopilot", ... }``: the waypoints are the autopilot's mission,
    flown at ``speed_m_s`` from the first at t = 0 (``core.missions.track_from_items``)."""

    speed_m_s: float
    loop: bool = False


@dataclass(frozen=True)
class VehicleSpec:
    id: int
    params: VehicleParams
    trajectory: Trajectory | None  # None: the autopilot's mission (``mission``), known once downloaded
    initial_position_m: tuple[float, float]
    initial_heading_rad: float  # phi, counter-clockwise from east
    mission: AutopilotMission | None = None
    icao_address: int | None = None  # its ADS-B out, if it has one: not traffic to avoid (core.traffic)


@dataclass(frozen=True)
class IntruderSpec:
    """An aircraft outside the swarm (``[[intruders]]``): it flies its trajectory whatever the swarm
    does, runs no controller, shares nothing, and is seen only on ADS-B (docs/mavlink.md "Traffic")."""

    icao_address: int
    trajectory: Trajectory
    altitude_m: float  # above the origin
    emitter_type: int = 1  # ADSB_EMITTER_TYPE_LIGHT
    trajectory_table: Mapping[str, Any] = field(default_factory=dict)  # as written, for the simulators' processes


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    step_s: float
    law: str
    geometry: SwarmGeometry
    vehicles: tuple[VehicleSpec, ...]
    origin: GeoOrigin
    sections: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[Violation, ...] = ()
    heading_law: str = "eq15"  # params.HEADING_LAWS: eq. 15 or the standoff law (docs/controller.md section 12)
    intruders: tuple[IntruderSpec, ...] = ()

    @property
    def ids(self) -> np.ndarray:
        return np.array([v.id for v in self.vehicles], dtype=int)

    def gains(self) -> ControlGains:
        return ControlGains.of([v.params for v in self.vehicles])

    def tracks(self) -> DesiredTracks:
        self.require_file_tracks("the desired tracks")
        return DesiredTracks([v.trajectory for v in self.vehicles])

    def require_file_tracks(self, what: str) -> None:
        """ConfigError naming every vehicle whose track is its autopilot's mission: only the agent
        beside that autopilot knows it (``what``: who needs every track, e.g. ``swarm-sim batch``)."""
        problems = [Violation("autopilot_mission", f"vehicles[id={v.id}].trajectory: mission = \"autopilot\" is "
                                                   f"downloaded by the agent from its own autopilot at start-up; "
                                                   f"{what} needs the track in the scenario (a track or a mission file)")
                    for v in self.vehicles if v.trajectory is None]
        if problems:
            raise ConfigError(problems, f"scenario {self.name!r}")

    def vehicle(self, vehicle_id: int) -> VehicleSpec:
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise KeyError(f"scenario {self.name!r} has no vehicle {vehicle_id}")

    def metrics_params(self) -> dict:
        g = self.geometry
        return {
            "R_m": g.comm_range_m, "r_m": g.safe_distance_m, "r_alpha_m": g.r_alpha_m,
            "R_alpha_m": g.R_alpha_m, "h_alpha_m": g.h_alpha_m, "sigma": g.sigma, "law": self.law,
            "heading_law": self.heading_law,
        }


# --- Loading -------------------------------------------------------------------------------


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override (``KEY=VALUE``, TOML values) and validate a scenario file."""
    raw = read_scenario_toml(path)
    apply_overrides(raw, overrides)
    return scenario_from_dict(raw, source=str(path))


# A scenario file larger than this is refused unread: the shipped ones are under 20 kB.
MAX_SCENARIO_BYTES = 1 << 20

def read_scenario_toml(path: str | Path, _depth: int = 0) -> dict:
    """The file's tables, with ``scenario.extends = "base.toml"`` merged underneath.

    A variant names its base (relative to itself) and states only what differs: tables merge
    key by key, anything else (numbers, arrays, the vehicle list) replaces the base's value.
    """
    path = Path(path)
    check_readable(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, ValueError) as exc:  # ValueError: TOML, UTF-8, a NUL in the path
        raise ConfigError([Violation("toml", f"{path}: {exc}")], str(path)) from None
    _resolve_mission_paths(raw, path.parent)
    meta = raw.get("scenario", {})
    base_name = meta.pop("extends", None) if isinstance(meta, dict) else None
    if base_name is None:
        return raw
    if _depth > 8:
        raise ConfigError([Violation("extends", f"{path}: scenario.extends nests too deep (a cycle?)")], str(path))
    base = read_scenario_toml(path.parent / str(base_name), _depth + 1)
    return _merge(base, raw)


def check_readable(path: Path, unreadable_rule: str = "toml") -> None:
    """Refuse, before reading a byte, what is not a regular file of at most ``MAX_SCENARIO_BYTES``
    (rule ``file``): a FIFO or a device would block or never end (a scenario, its ``extends``, a
    campaign spec). A path that does not stat is refused under ``unreadable_rule``."""
    try:
        st = os.stat(path)
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise ConfigError([Violation(unreadable_rule, f"{path}: {exc}")], str(path)) from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError([Violation("file", f"{path}: not a regular file (a FIFO, a device or a directory): not read")],
                          str(path))
    if st.st_size > MAX_SCENARIO_BYTES:
        raise ConfigError([Violation("file", f"{path}: {st.st_size} bytes, over the {MAX_SCENARIO_BYTES} a scenario "
                                             "may have: not read")], str(path))


def _resolve_mission_paths(raw: dict, directory: Path) -> None:
    """Mission files named relative to the scenario file that names them (a base's stay its own)."""
    vehicles = raw.get("vehicles")
    for entry in vehicles if isinstance(vehicles, list) else ():
        trajectory = entry.get("trajectory") if isinstance(entry, dict) else None
        mission = trajectory.get("mission") if isinstance(trajectory, dict) else None
        if isinstance(mission, str) and mission != AUTOPILOT_MISSION:
            trajectory["mission"] = str(directory / mission)


def _merge(base: dict, over: Mapping) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_overrides(raw: dict, overrides: Sequence[str]) -> None:
    """``swarm.h_alpha_m=21``, ``vehicle_types.slow.gamma_m_s=0.05``, ``vehicles.3.kappa_o_m_s=0.1``.

    ``vehicles.<id>`` selects the vehicle with that id. Values are TOML (numbers, strings, arrays).
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError([Violation("override", f"{item!r}: expected KEY=VALUE")], "--set")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word is a string
        parts = key.strip().split(".")
        node: Any = raw
        for depth, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                matches = [v for v in node if isinstance(v, dict) and str(v.get("id")) == part]
                if not matches:
                    raise ConfigError([Violation("override", f"{key}: no vehicle with id {part}")], "--set")
                node = matches[0]
            elif isinstance(node, dict):
                node = node.setdefault(part, {})
            else:
                break
        if not isinstance(node, dict):
            raise ConfigError([Violation("override", f"{key}: does not name a table field")], "--set")
        node[parts[-1]] = value


def _num(table: Mapping, key: str, where: str, problems: list[Violation], default=None, positive=True):
    value = table.get(key, default)
    if value is None:
        problems.append(Violation("missing", f"{where}.{key}: required"))
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        problems.append(Violation("number", f"{where}.{key}: must be a finite number, got {value!r}"))
        return math.nan
    if positive and value <= 0:
        problems.append(Violation("positive", f"{where}.{key}: must be > 0, got {value!r}"))
    return float(value)


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _unknown(table: Mapping, allowed: set, where: str, problems: list[Violation]) -> None:
    for key in sorted(set(table) - allowed):
        problems.append(Violation("unknown_key", f"{where}.{key}: unknown key (allowed: {', '.join(sorted(allowed))})"))


def _table(raw: Mapping, key: str, problems: list[Violation], required: bool = True) -> dict:
    value = raw.get(key, None)
    if value is None:
        if required:
            problems.append(Violation("missing", f"[{key}]: required section"))
        return {}
    if not isinstance(value, dict):
        problems.append(Violation("type", f"[{key}]: must be a table"))
        return {}
    return value


def scenario_from_dict(raw: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Build and validate; raise ConfigError listing every refusal."""
    raw = copy.deepcopy(dict(raw))
    problems: list[Violation] = []
    _unknown(raw, _TOP_KEYS, "", problems)
    problems += [Violation("type", f"[{k}]: must be a table") for k in OWNED_SECTIONS
                 if k in raw and not isinstance(raw[k], dict)]  # their owners read them as tables

    meta = _table(raw, "scenario", problems)
    _unknown(meta, _SCENARIO_KEYS, "scenario", problems)
    name = str(meta.get("name", Path(source).stem))
    duration = _num(meta, "duration_s", "scenario", problems, default=600.0)
    step = _num(meta, "step_s", "scenario", problems, default=0.01)
    law = meta.get("law", "eq23")
    if law not in TRACKING_LAWS:
        problems.append(Violation("law", f"scenario.law: must be one of {TRACKING_LAWS}, got {law!r}"))
    heading_law = meta.get("heading_law", "eq15")
    if heading_law not in HEADING_LAWS:
        problems.append(Violation("heading_law", f"scenario.heading_law: must be one of {HEADING_LAWS}, "
                                                 f"got {heading_law!r}"))
        heading_law = "eq15"  # the rules below are still checked, against the paper's law

    origin_raw = _table(raw, "origin", problems, required=False)
    _unknown(origin_raw, {"lat_deg", "lon_deg", "alt_m"}, "origin", problems)
    lat, lon, alt = (origin_raw.get(k, getattr(CMAC, k)) for k in ("lat_deg", "lon_deg", "alt_m"))
    origin_valid = _finite(lat) and -90 <= lat <= 90 and _finite(lon) and -180 <= lon <= 180 and _finite(alt)
    if not origin_valid:
        problems.append(Violation("origin", f"origin: lat_deg in [-90, 90], lon_deg in [-180, 180], alt_m a finite "
                                            f"number, got {lat!r}, {lon!r}, {alt!r}"))
    # a refused origin refuses the scenario; the mission files are still read (about CMAC) for their own errors
    origin = GeoOrigin(float(lat), float(lon), float(alt)) if origin_valid else CMAC
    vehicles = _vehicles(raw, origin, problems)
    intruders = _intruders(raw, {v.icao_address for v in vehicles if v.icao_address is not None}, problems)
    max_r_b = max((v.params.r_b_m for v in vehicles if math.isfinite(v.params.r_b_m)), default=0.0)

    swarm = _table(raw, "swarm", problems)
    _unknown(swarm, _SWARM_KEYS, "swarm", problems)
    optional = {k: _num(swarm, k, "swarm", problems) for k in ("r_alpha_m", "R_alpha_m", "h_alpha_m") if k in swarm}
    geometry = SwarmGeometry.with_defaults(
        _num(swarm, "comm_range_m", "swarm", problems),
        _num(swarm, "safe_distance_m", "swarm", problems),
        max_r_b,
        sigma=_num(swarm, "sigma", "swarm", problems, default=0.1),
        **optional,
    )
    problems += check_geometry(geometry, max_r_b)
    for v in vehicles:
        speed = v.mission.speed_m_s if v.trajectory is None else v.trajectory.max_speed_m_s()
        problems += check_vehicle(f"vehicles[id={v.id}]", v.params, speed, heading_law)

    refusals, warnings = split(problems)
    if refusals:
        raise ConfigError(refusals, source)
    return Scenario(
        name=name,
        description=str(meta.get("description", "")),
        duration_s=duration,
        step_s=step,
        law=law,
        geometry=geometry,
        vehicles=tuple(vehicles),
        origin=origin,
        sections={k: raw[k] for k in OWNED_SECTIONS if k in raw},
        warnings=tuple(warnings),
        heading_law=heading_law,
        intruders=tuple(intruders),
    )


def _vehicles(raw: Mapping, origin: GeoOrigin, problems: list[Violation]) -> list[VehicleSpec]:
    types = _table(raw, "vehicle_types", problems, required=False)
    entries = raw.get("vehicles")
    if not isinstance(entries, list) or not entries:
        problems.append(Violation("missing", "[[vehicles]]: at least one vehicle is required"))
        return []
    out: list[VehicleSpec] = []
    seen: set[int] = set()
    addresses: set[int] = set()
    for k, entry in enumerate(entries):
        where = f"vehicles[{k}]"
        if not isinstance(entry, dict):
            problems.append(Violation("type", f"{where}: must be a table"))
            continue
        _unknown(entry, _VEHICLE_KEYS, where, problems)
        vid = entry.get("id")
        if isinstance(vid, bool) or not isinstance(vid, int) or not 1 <= vid <= MAX_VEHICLE_ID:
            problems.append(Violation("vehicle_id", f"{where}.id: must be an integer in 1..{MAX_VEHICLE_ID}, got {vid!r}"))
            continue
        if vid in seen:
            problems.append(Violation("vehicle_id", f"{where}.id: {vid} is used twice"))
        seen.add(vid)
        where = f"vehicles[id={vid}]"
        merged: dict = {}
        type_name = entry.get("type")
        if type_name is not None:
            if not isinstance(type_name, str) or type_name not in types or not isinstance(types[type_name], dict):
                problems.append(Violation("vehicle_type", f"{where}.type: no [vehicle_types.{type_name}]"))
            else:
                _unknown(types[type_name], set(VEHICLE_FIELDS), f"vehicle_types.{type_name}", problems)
                merged.update(types[type_name])
        merged.update({f: entry[f] for f in VEHICLE_FIELDS if f in entry})
        params = VehicleParams(**{f: _num(merged, f, where, problems) for f in VEHICLE_FIELDS})
        spec = entry.get("trajectory")
        mission = None
        if isinstance(spec, dict) and "mission" in spec:
            found = _mission(spec, origin, f"{where}.trajectory", problems)
            if found is None:
                continue
            trajectory, mission = found
        else:
            try:
                trajectory = trajectory_from_dict(spec, f"{where}.trajectory")
            except TrajectoryError as exc:
                problems.append(Violation("trajectory", str(exc)))
                continue
        start = entry.get("initial_position_m")
        if start is None and trajectory is None:
            problems.append(Violation("missing", f"{where}.initial_position_m: required with mission = "
                                                 f"\"{AUTOPILOT_MISSION}\" (the track is known only once downloaded)"))
            continue
        if start is None:
            start = tuple(float(x) for x in trajectory.position(0.0))
        elif not (isinstance(start, list) and len(start) == 2
                  and all(_finite(x) and abs(x) <= MAX_ABS_COORDINATE_M for x in start)):
            problems.append(Violation("type", f"{where}.initial_position_m: must be [east, north] metres, within "
                                              f"{MAX_ABS_COORDINATE_M:g}"))
            continue
        heading = _num(entry, "initial_heading_rad", where, problems, default=None, positive=False)
        icao = _icao_address(entry, where, problems, addresses, required=False)
        out.append(VehicleSpec(vid, params, trajectory, (float(start[0]), float(start[1])), heading, mission, icao))
    return out


def _icao_address(entry: Mapping, where: str, problems: list[Violation], taken: set[int],
                  required: bool) -> int | None:
    """``entry``'s ICAO address, added to ``taken``; None (and a problem unless optional and absent)."""
    icao = entry.get("icao_address")
    if icao is None and not required:
        return None
    if isinstance(icao, bool) or not isinstance(icao, int) or not 1 <= icao <= MAX_ICAO_ADDRESS:
        problems.append(Violation("icao_address", f"{where}.icao_address: must be an integer in "
                                                  f"1..0x{MAX_ICAO_ADDRESS:X}, got {icao!r}"))
        return None
    if icao in taken:
        problems.append(Violation("icao_address", f"{where}.icao_address: 0x{icao:06X} is used twice"))
    taken.add(icao)
    return icao


def _intruders(raw: Mapping, members: set[int], problems: list[Violation]) -> list[IntruderSpec]:
    entries = raw.get("intruders", [])
    if not isinstance(entries, list):
        problems.append(Violation("type", "[[intruders]]: must be an array of tables"))
        return []
    out: list[IntruderSpec] = []
    seen = set(members)  # an intruder's address is none of the swarm's
    for k, entry in enumerate(entries):
        where = f"intruders[{k}]"
        if not isinstance(entry, dict):
            problems.append(Violation("type", f"{where}: must be a table"))
            continue
        _unknown(entry, _INTRUDER_KEYS, where, problems)
        icao = _icao_address(entry, where, problems, seen, required=True)
        if icao is None:
            continue
        emitter = entry.get("emitter_type", 1)
        if isinstance(emitter, bool) or not isinstance(emitter, int) or not 0 <= emitter <= MAX_EMITTER_TYPE:
            problems.append(Violation("emitter_type", f"{where}.emitter_type: must be an ADSB_EMITTER_TYPE, an integer "
                                                      f"in 0..{MAX_EMITTER_TYPE}, got {emitter!r}"))
        altitude = _num(entry, "altitude_m", where, problems, positive=False)
        try:
            trajectory = trajectory_from_dict(entry.get("trajectory"), f"{where}.trajectory")
        except TrajectoryError as exc:
            problems.append(Violation("trajectory", str(exc)))
            continue
        out.append(IntruderSpec(icao, trajectory, altitude, emitter, dict(entry["trajectory"])))
    return out


def _mission(spec: dict, origin: GeoOrigin, where: str, problems: list[Violation]
             ) -> tuple[Trajectory | None, AutopilotMission | None] | None:
    """``{ mission = FILE | "autopilot", speed_m_s, loop }``: (the file's track, None) or (None, the
    autopilot's mission); None with the problems added."""
    found = len(problems)
    _unknown(spec, _MISSION_KEYS, where, problems)
    speed = _num(spec, "speed_m_s", where, problems)
    loop = spec.get("loop", False)
    if not isinstance(loop, bool):
        problems.append(Violation("type", f"{where}.loop: must be true or false, got {loop!r}"))
    name = spec["mission"]
    if not isinstance(name, str) or not name:
        problems.append(Violation("type", f"{where}.mission: must be a file's path or \"{AUTOPILOT_MISSION}\", "
                                          f"got {name!r}"))
    if len(problems) > found:
        return None
    if name == AUTOPILOT_MISSION:
        problems.append(Violation("autopilot_mission", f"{where}.mission: \"{AUTOPILOT_MISSION}\": the track is "
                                                       f"known once the agent has downloaded it; swarm-sim batch and "
                                                       f"run refuse it", severity="warn"))
        return None, AutopilotMission(speed, loop)
    try:
        return mission_track(name, origin, speed, loop), None
    except MissionError as exc:
        problems.extend(MissionViolation(v.rule, f"{where}.mission {exc.source}: {v.message}",
                                         item=getattr(v, "item", "")) for v in exc.violations)
        return None


# --- Initial state (Remark 4.1, Theorem 5.1) -------------------------------------------------


@dataclass(frozen=True)
class InitialState:
    position_m: np.ndarray  # z_i(0), (N, 2)
    heading_rad: np.ndarray  # phi_i(0), (N,)
    aux_position_m: np.ndarray  # z^alpha_i(0), (N, 2)
    target_m: np.ndarray  # z^o_i(0) = z^alpha_i(0)
    heading_matched: np.ndarray  # (N,) bool: phi^alpha(0) = phi(0) was reachable
    warnings: tuple[Violation, ...]  # one per vehicle whose phi^alpha(0) = phi(0) was not


def initial_state(scenario: Scenario) -> InitialState:
    """Place the auxiliaries per Remark 4.1; refuse (ConfigError) if two start within r^alpha."""
    from swarm_agent.core.control import initial_aux_position
    from swarm_agent.core.params import check_initial_aux

    position = np.array([v.initial_position_m for v in scenario.vehicles], dtype=float)
    heading = np.array([v.initial_heading_rad for v in scenario.vehicles], dtype=float)
    aux, matched = initial_aux_position(position, heading, scenario.gains(), scenario.heading_law)
    problems = check_initial_aux(scenario.ids, aux, scenario.geometry)
    if problems:
        raise ConfigError(problems, f"scenario {scenario.name!r} initial state")
    warnings = tuple(
        Violation("initial_heading", f"vehicles[id={vid}]: initial heading {phi:.4g} rad is beyond Remark 4.1's "
                                     f"reach (theta0 = phi(0) / s(D0) would exceed pi): theta0 is clipped to +-pi "
                                     f"and the heading loop absorbs the rest", severity="warn")
        for vid, phi, ok in zip(scenario.ids.tolist(), heading.tolist(), matched.tolist()) if not ok
    )
    return InitialState(position, heading, aux, aux.copy(), matched, warnings)
