"""A campaign's specification (TOML): the distribution its encounters are drawn from.

A spec carries a scenario's ``[swarm]`` and ``[vehicle_types]`` tables (every encounter flies
with them), the ``[radio]`` and ``[batch]`` degradations and the ``[margins]`` every encounter
shares, and two tables of its own: ``[campaign]`` (duration, control rate, law, encounters per
vectorised batch) and ``[encounters]`` (aircraft per encounter, types, geometries, speeds). docs/campaign.md
describes each field; a wrong one is refused naming it and the rule it breaks.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from sim_bridge.batch.engine import BatchModel
from sim_bridge.radio import RadioParams
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict
from swarm_agent.config.scenario import apply_overrides, check_readable
from swarm_agent.core.control import TRACKING_LAWS
from swarm_agent.core.intruders import guarantee_speed_m_s
from swarm_agent.core.margins import MarginSettings
from swarm_agent.core.params import (
    HEADING_LAWS,
    VEHICLE_FIELDS,
    SwarmGeometry,
    VehicleParams,
    check_geometry,
    check_vehicle,
)
from swarm_agent.core.traffic import TrafficSettings

GEOMETRIES = ("crossing", "head_on", "overtaking", "converging", "random_waypoints")
MAX_AIRCRAFT = 16
_TOP_KEYS = {"campaign", "encounters", "swarm", "vehicle_types", "radio", "batch", "margins", "traffic"}
_SWARM_KEYS = {"comm_range_m", "safe_distance_m", "r_alpha_m", "R_alpha_m", "h_alpha_m", "sigma"}


@dataclass(frozen=True)
class CampaignSettings:
    """``[campaign]``."""

    name: str = "campaign"
    description: str = ""
    duration_s: float = 600.0  # of each encounter
    control_rate_hz: float = 20.0  # the agent's: the step, the turn rate held between ticks
    law: str = "eq23"
    heading_law: str = "eq15"  # params.HEADING_LAWS
    chunk_encounters: int = 250  # encounters flown in one set of arrays; fixed, so results do not depend on workers
    settle_fraction: float = 0.25  # liveness is judged where the desired tracks are h^alpha apart over this last share
    deadlock_open_s: float | None = None  # a conflict open this long at the end is a deadlock; None: CampaignSpec's

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "campaign") -> "CampaignSettings":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "campaign") -> list[Violation]:
        out = []
        for name in ("duration_s", "control_rate_hz", "deadlock_open_s"):
            value = getattr(self, name)
            if name == "deadlock_open_s" and value is None:
                continue
            if not _number(value) or value <= 0:
                out.append(Violation("positive", f"{where}.{name}: must be a finite number > 0, got {value!r}"))
        if not _number(self.settle_fraction) or not 0.0 < self.settle_fraction < 1.0:
            out.append(Violation("fraction", f"{where}.settle_fraction: must be a number in (0, 1), got {self.settle_fraction!r}"))
        if self.law not in TRACKING_LAWS:
            out.append(Violation("law", f"{where}.law: must be one of {TRACKING_LAWS}, got {self.law!r}"))
        if self.heading_law not in HEADING_LAWS:
            out.append(Violation("heading_law", f"{where}.heading_law: must be one of {HEADING_LAWS}, "
                                                f"got {self.heading_law!r}"))
        if not _integer(self.chunk_encounters) or self.chunk_encounters < 1:
            out.append(Violation("positive", f"{where}.chunk_encounters: must be an integer >= 1, got {self.chunk_encounters!r}"))
        return out


@dataclass(frozen=True)
class EncounterSettings:
    """``[encounters]``: what each encounter is drawn from, uniformly."""

    aircraft_min: int = 2
    aircraft_max: int = 8
    types: tuple[str, ...] = ()  # default: every vehicle type
    geometries: tuple[str, ...] = GEOMETRIES
    speed_fraction_min: float = 0.7  # each desired track's speed over its type's v_d, drawn in [this, 1]
    meet_fraction_max: float = 0.5  # the tracks must meet within this share of the duration
    silent_probability: float = 0.0  # chance that one aircraft's agent falls silent before the tracks meet
    intruder_probability: float = 0.0  # chance that an intruder crosses the encounter (docs/controller.md section 13)
    # its speed over Theorem 13.1's bound (the least kappa^alpha of the types), log-uniform in [min, max]
    intruder_speed_ratio_min: float = 0.25
    intruder_speed_ratio_max: float = 4.0

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "encounters") -> "EncounterSettings":
        raw = dict(raw)
        for key in ("types", "geometries"):
            if isinstance(raw.get(key), list):
                raw[key] = tuple(raw[key])
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "encounters") -> list[Violation]:
        out = []
        if not (_integer(self.aircraft_min) and _integer(self.aircraft_max)
                and 2 <= self.aircraft_min <= self.aircraft_max <= MAX_AIRCRAFT):
            out.append(Violation("aircraft", f"{where}.aircraft_min and {where}.aircraft_max: integers with 2 <= min <= max <= "
                                             f"{MAX_AIRCRAFT}, got {self.aircraft_min!r}, {self.aircraft_max!r}"))
        bad = not isinstance(self.geometries, tuple) or any(g not in GEOMETRIES for g in self.geometries)
        if not self.geometries or bad:
            out.append(Violation("geometry", f"{where}.geometries: one or more of {GEOMETRIES}, got {self.geometries!r}"))
        if not isinstance(self.types, tuple) or not all(isinstance(t, str) for t in self.types):
            out.append(Violation("types", f"{where}.types: a list of vehicle type names, got {self.types!r}"))
        if not (_number(self.speed_fraction_min) and 0 < self.speed_fraction_min <= 1):
            out.append(Violation("fraction", f"{where}.speed_fraction_min: must be in (0, 1], got {self.speed_fraction_min!r}"))
        if not (_number(self.meet_fraction_max) and 0 < self.meet_fraction_max < 1):
            out.append(Violation("fraction", f"{where}.meet_fraction_max: must be in (0, 1), got {self.meet_fraction_max!r}"))
        for name in ("silent_probability", "intruder_probability"):
            value = getattr(self, name)
            if not (_number(value) and 0 <= value <= 1):
                out.append(Violation("fraction", f"{where}.{name}: must be in [0, 1], got {value!r}"))
        low, high = self.intruder_speed_ratio_min, self.intruder_speed_ratio_max
        if not (_number(low) and _number(high) and 0 < low <= high):
            out.append(Violation("intruder_speed", f"{where}.intruder_speed_ratio_min and _max: numbers with "
                                                   f"0 < min <= max, got {low!r}, {high!r}"))
        return out


@dataclass(frozen=True)
class CampaignSpec:
    campaign: CampaignSettings
    encounters: EncounterSettings
    geometry: SwarmGeometry
    vehicle_types: Mapping[str, VehicleParams]
    radio: RadioParams  # its seed is replaced by each encounter's
    batch: BatchModel
    margins: MarginSettings
    raw: Mapping[str, Any]  # the tables as read (after --set), for the encounters' scenario files
    traffic: TrafficSettings = TrafficSettings()

    @property
    def intruder_bound_m_s(self) -> float:
        """Theorem 13.1's bound on an intruder's speed for these types (``core.intruders``)."""
        return guarantee_speed_m_s(np.array([p.kappa_alpha_m_s for p in self.vehicle_types.values()]))

    @property
    def step_s(self) -> float:
        return 1.0 / self.campaign.control_rate_hz

    @property
    def types(self) -> tuple[str, ...]:
        return self.encounters.types or tuple(self.vehicle_types)

    @property
    def deadlock_open_s(self) -> float:
        """How long a conflict must have been open at the end to be a deadlock: ``[campaign]``'s,
        or the time the slowest auxiliary takes to cross an avoidance disc, 2 h^alpha / min v^d.
        Two auxiliaries that pass each other are out of each other's h^alpha within about that."""
        if self.campaign.deadlock_open_s is not None:
            return self.campaign.deadlock_open_s
        return 2.0 * self.geometry.h_alpha_m / min(self.vehicle_types[t].desired_speed_m_s for t in self.types)

    @property
    def max_r_b_m(self) -> float:
        return max(p.r_b_m for p in self.vehicle_types.values())


def load_spec(path: str | Path, overrides: tuple[str, ...] | list[str] = ()) -> CampaignSpec:
    path = Path(path)
    check_readable(path, unreadable_rule="file")
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, ValueError) as exc:  # ValueError: TOML, UTF-8, a NUL in the path
        raise ConfigError([Violation("file", f"{path}: {exc}")], str(path)) from None
    apply_overrides(raw, overrides)
    return spec_from_dict(raw, str(path))


def spec_from_dict(raw: Mapping[str, Any], source: str = "campaign spec") -> CampaignSpec:
    """Build and validate; raise ConfigError listing every refusal."""
    problems: list[Violation] = [
        Violation("unknown_key", f"{k}: unknown table (allowed: {', '.join(sorted(_TOP_KEYS))})")
        for k in sorted(set(raw) - _TOP_KEYS)
    ]

    def table(cls, name: str):
        value = raw.get(name, {})
        if not isinstance(value, dict):
            problems.append(Violation("type", f"[{name}]: must be a table, got {value!r}"))
            return None
        try:
            return cls.from_dict(dict(value), name)
        except ConfigError as exc:
            problems.extend(exc.violations)
            return None

    campaign, encounters = table(CampaignSettings, "campaign"), table(EncounterSettings, "encounters")
    radio, batch = table(RadioParams, "radio"), table(BatchModel, "batch")
    margins = table(MarginSettings, "margins")
    traffic = table(TrafficSettings, "traffic")
    types = _vehicle_types(raw.get("vehicle_types", {}), problems)
    geometry = _geometry(raw.get("swarm", {}), types, problems)
    if encounters is not None and types:
        unknown = [t for t in encounters.types if t not in types]
        if unknown:
            problems.append(Violation("types", f"encounters.types: {unknown} are not in [vehicle_types] ({sorted(types)})"))
    if problems:
        raise ConfigError(problems, source)
    return CampaignSpec(campaign, encounters, geometry, types, radio, batch, margins, raw, traffic)


def _vehicle_types(raw: Any, problems: list[Violation]) -> dict[str, VehicleParams]:
    if not isinstance(raw, dict) or not raw:
        problems.append(Violation("missing", "[vehicle_types]: at least one vehicle type is required"))
        return {}
    out = {}
    for name, table in raw.items():
        where = f"vehicle_types.{name}"
        if not isinstance(table, dict) or set(table) != set(VEHICLE_FIELDS):
            problems.append(Violation("vehicle_type", f"{where}: needs exactly {', '.join(VEHICLE_FIELDS)}"))
            continue
        if not all(_number(v) for v in table.values()):
            problems.append(Violation("number", f"{where}: every field must be a finite number"))
            continue
        p = VehicleParams(**{k: float(v) for k, v in table.items()})
        # the tracks drawn fly at most v_d, so the track-speed rule is met by construction
        problems.extend(v for v in check_vehicle(where, p, p.desired_speed_m_s) if v.severity != "warn")
        out[name] = p
    return out


def _geometry(raw: Any, types: Mapping[str, VehicleParams], problems: list[Violation]) -> SwarmGeometry | None:
    if not isinstance(raw, dict) or not {"comm_range_m", "safe_distance_m"} <= set(raw):
        problems.append(Violation("missing", "[swarm]: needs comm_range_m and safe_distance_m"))
        return None
    unknown = sorted(set(raw) - _SWARM_KEYS)
    if unknown or not all(_number(v) for v in raw.values()):
        problems.append(Violation("swarm", f"[swarm]: finite numbers among {sorted(_SWARM_KEYS)}, got {dict(raw)!r}"))
        return None
    max_r_b = max((p.r_b_m for p in types.values()), default=0.0)
    optional = {k: float(raw[k]) for k in ("r_alpha_m", "R_alpha_m", "h_alpha_m") if k in raw}
    geometry = SwarmGeometry.with_defaults(float(raw["comm_range_m"]), float(raw["safe_distance_m"]), max_r_b,
                                           sigma=float(raw.get("sigma", 0.1)), **optional)
    problems.extend(check_geometry(geometry, max_r_b))
    return geometry


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _integer(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)

