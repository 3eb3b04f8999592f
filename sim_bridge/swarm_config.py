"""How a swarm run is configured: the ``[sitl]`` table, the run's options, and the checks a run
applies to a scenario's ``[agent]``, ``[radio]`` and ``[sitl]`` tables before it starts anything
(``swarm-sim check`` applies the same)."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

from sim_bridge.radio import RadioParams
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.model import orbit_radius_m
from sim_bridge.sitl.truth import TRUTH_RATE_HZ
from swarm_agent.agent import check_peer_area_cells, check_turn_rate_reachable
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict
from swarm_agent.config.scenario import Scenario
from swarm_agent.core.neighbours import check_ghost_margin


AUTOPILOTS = ("ours", "arduplane")  # our SITL (sim_bridge.sitl), the real firmware (sim_bridge.firmware_fleet)


@dataclass(frozen=True)
class SitlSettings:
    """The ``[sitl]`` section: which autopilot flies the aircraft in swarm runs, and how they behave
    (``roll_tc_s``, ``guided_timeout_s`` and the wind are our SITL's; the firmware has its own)."""

    autopilot: str = "ours"
    roll_tc_s: float = VehicleConfig.roll_tc_s
    roll_delay_s: float = VehicleConfig.roll_delay_s
    turn_efficiency: float = VehicleConfig.turn_efficiency
    guided_timeout_s: float = VehicleConfig.guided_timeout_s
    loiter_radius_m: float = VehicleConfig.loiter_radius_m
    wind_speed_m_s: float = VehicleConfig.wind_speed_m_s
    wind_from_deg: float = VehicleConfig.wind_from_deg
    truth_rate_hz: float = TRUTH_RATE_HZ

    @classmethod
    def from_dict(cls, raw: dict) -> "SitlSettings":
        return settings_from_dict(cls, raw, "sitl")

    def check(self, where: str = "sitl") -> list[Violation]:
        out = []
        if self.autopilot not in AUTOPILOTS:
            out.append(Violation("autopilot", f"{where}.autopilot: one of {AUTOPILOTS}, got {self.autopilot!r}"))
        for k, v in vars(self).items():
            if k == "autopilot":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                out.append(Violation("number", f"{where}.{k}: must be a finite number, got {v!r}"))
            elif k in _SITL_POSITIVE and v <= 0:
                out.append(Violation("positive", f"{where}.{k}: must be > 0, got {v!r}"))
            elif k in ("wind_speed_m_s", "roll_delay_s") and v < 0:
                out.append(Violation("non_negative", f"{where}.{k}: must be >= 0, got {v!r}"))
        return out


_SITL_POSITIVE = ("roll_tc_s", "turn_efficiency", "guided_timeout_s", "loiter_radius_m", "truth_rate_hz")


@dataclass(frozen=True)
class SwarmSections:
    """The tables of a scenario that a swarm run reads besides the swarm itself."""

    agent: AgentSettings
    radio: RadioParams
    sitl: SitlSettings
    warnings: tuple[Violation, ...]  # what the run would fly with but should know (ghost margins)


def swarm_sections(scenario: Scenario) -> SwarmSections:
    """``[agent]``, ``[radio]`` and ``[sitl]``, each validated, and what they must agree on with
    the swarm: every vehicle's turn-rate limit within the bank limit, area cells wider than the
    radio hears. Everything wrong is refused together, before any process starts; this is also
    what ``swarm-sim check`` checks. Warned of: an aircraft that, once its agent is silent, could
    stray from its ghost point by more than the margin (the SITL's GUIDED timeout and loiter
    radius, ``core.neighbours.check_ghost_margin``)."""
    problems: list[Violation] = []

    def table(cls, name: str):
        try:
            return cls.from_dict(dict(scenario.sections.get(name, {})))
        except ConfigError as exc:
            problems.extend(exc.violations)
            return None

    agent, radio, sitl = table(AgentSettings, "agent"), table(RadioParams, "radio"), table(SitlSettings, "sitl")
    if agent is not None:
        for v in scenario.vehicles:
            problems += _refusals(check_turn_rate_reachable, scenario, v.id, agent)
        if radio is not None:
            problems += _refusals(check_peer_area_cells, scenario, agent, radio.range_m)
    if problems:
        raise ConfigError(problems, "swarm run")
    max_r_b_m = float(scenario.gains().r_b_m.max())
    bank_limit_rad = math.radians(agent.bank_limit_deg)  # the SITLs' roll limit (sitl_command)
    warnings = tuple(w for v in scenario.vehicles for w in check_ghost_margin(
        scenario.geometry, max_r_b_m, f"vehicles[id={v.id}]", v.params.speed_m_s, sitl.guided_timeout_s,
        orbit_radius_m(sitl.loiter_radius_m, v.params.speed_m_s, bank_limit_rad, sitl.turn_efficiency)))
    return SwarmSections(agent, radio, sitl, warnings)


def autopilot_warnings(autopilot: str) -> tuple[Violation, ...]:
    """What a run on this autopilot should know before it flies."""
    if autopilot != "arduplane":
        return ()
    return (Violation("ghost_model", (
        "autopilot arduplane: when its agent stops, a real ArduPlane stays in GUIDED and flies back to its "
        "GUIDED target point (where GUIDED was entered), not where its peers' ghost of it is (docs/mavlink.md)"),
        "warn"),)


def _refusals(check, *args) -> list[Violation]:
    try:
        check(*args)
    except ConfigError as exc:
        return exc.violations
    return []


@dataclass(frozen=True)
class SwarmOptions:
    """What ``swarm-sim run`` asks of a run besides the scenario."""

    out_dir: Path
    speedup: float = 1.0
    duration_s: float | None = None  # default: the scenario's
    loss: float | None = None
    latency_ms: float | None = None
    jitter_ms: float | None = None
    seed: int | None = None
    ready_timeout_s: float = 60.0  # wall seconds for every aircraft to be ready
    lead_s: float = 4.0  # wall seconds between launch and simulated time 0
    progress: bool = True
    python: str = sys.executable
    aircraft_per_sitl: int = 1  # > 1: aircraft of one speed share a SITL process (each keeps its endpoint)
    autopilot: str | None = None  # one of AUTOPILOTS; None: the scenario's [sitl] autopilot
    arduplane: Path | None = None  # the ArduPlane SITL binary, for autopilot "arduplane"

