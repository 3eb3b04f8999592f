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
from sim_bridge.sitl.firmware_params import firmware_params
from sim_bridge.sitl.model import orbit_radius_m
from sim_bridge.sitl.truth import TRUTH_RATE_HZ
from swarm_agent.agent import check_envelope, check_peer_area_cells, check_turn_rate_reachable
from swarm_agent.autopilots import arduplane
from swarm_agent.autopilots.base import Envelope
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.security_settings import SecuritySettings
from swarm_agent.core.frames import turn_radius_for_bank
from swarm_agent.core.neighbours import check_ghost_margin
from swarm_agent.core.intruders import check_speed_bound
from swarm_agent.core.traffic import TrafficSettings
from swarm_agent.core.wind import check_wind


AUTOPILOTS = ("ours", "arduplane")
OUR_AIRSPEED_RANGE = (0.5, 1.5)  # our SITL's AIRSPEED_MIN, AIRSPEED_MAX in swarm runs, times the vehicle's speed  # our SITL (sim_bridge.sitl), the real firmware (sim_bridge.firmware.fleet)


@dataclass(frozen=True)
class SitlSettings:
    """The ``[sitl]`` section: which autopilot flies the aircraft in swarm runs, and how they behave
    (``roll_tc_s`` and ``guided_timeout_s`` are our SITL's; the firmware has its own; the wind and
    ``loiter_radius_m`` go to both)."""

    autopilot: str = "ours"
    roll_tc_s: float = VehicleConfig.roll_tc_s
    roll_delay_s: float = VehicleConfig.roll_delay_s
    turn_efficiency: float = VehicleConfig.turn_efficiency
    guided_timeout_s: float = VehicleConfig.guided_timeout_s
    loiter_radius_m: float = VehicleConfig.loiter_radius_m
    wind_speed_m_s: float = VehicleConfig.wind_speed_m_s
    wind_from_deg: float = VehicleConfig.wind_from_deg
    wind_turbulence_m_s: float = VehicleConfig.wind_turbulence_m_s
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
            elif k in ("wind_speed_m_s", "wind_turbulence_m_s", "roll_delay_s") and v < 0:
                out.append(Violation("non_negative", f"{where}.{k}: must be >= 0, got {v!r}"))
        return out


_SITL_POSITIVE = ("roll_tc_s", "turn_efficiency", "guided_timeout_s", "loiter_radius_m", "truth_rate_hz")


@dataclass(frozen=True)
class SwarmSections:
    """The tables of a scenario that a swarm run reads besides the swarm itself."""

    agent: AgentSettings
    radio: RadioParams
    sitl: SitlSettings
    security: SecuritySettings
    warnings: tuple[Violation, ...]  # what the run would fly with but should know (ghost margins)


def swarm_sections(scenario: Scenario) -> SwarmSections:
    """``[agent]``, ``[radio]``, ``[sitl]``, ``[security]`` and ``[traffic]``, each validated, and what they must agree on with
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
    security = table(SecuritySettings, "security")
    traffic = table(TrafficSettings, "traffic")  # read by each agent (core.traffic)
    if agent is not None:
        for v in scenario.vehicles:
            problems += _refusals(check_turn_rate_reachable, scenario, v.id, agent)
            if sitl is not None:
                envelope = simulated_envelope(sitl.autopilot, agent, v.params.speed_m_s)
                problems += _refusals(check_envelope, scenario, v.id, agent, envelope)
        if radio is not None:
            problems += _refusals(check_peer_area_cells, scenario, agent, radio.range_m)
    if problems:
        raise ConfigError(problems, "swarm run")
    max_r_b_m = float(scenario.gains().r_b_m.max())
    bank_limit_rad = math.radians(agent.bank_limit_deg)  # the SITLs' roll limit (sitl_command)
    firmware = sitl.autopilot == "arduplane"
    # the firmware's roll setpoints lapse after its fixed 3 s; our SITL's after [sitl] guided_timeout_s
    lapse_s = arduplane.SETPOINT_LAPSE_S + arduplane.ROLL_RESPONSE_S if firmware else sitl.guided_timeout_s
    warnings = []
    for v in scenario.vehicles:
        who = f"vehicles[id={v.id}]"
        airspeed = v.params.speed_m_s
        ground_speed = airspeed + sitl.wind_speed_m_s  # the fastest over the ground, wind behind
        # the airframe's tightest turn over the ground, as the agent or the SITL knows it (the wider)
        turn_m = float(turn_radius_for_bank(bank_limit_rad, ground_speed, min(agent.turn_efficiency, sitl.turn_efficiency)))
        loiter_m = (abs(sitl.loiter_radius_m) + arduplane.LOITER_RADIUS_EXCESS_M if firmware
                    else orbit_radius_m(sitl.loiter_radius_m, airspeed, bank_limit_rad, sitl.turn_efficiency))
        warnings += check_ghost_margin(scenario.geometry, max_r_b_m, who, ground_speed, lapse_s,
                                       agent.reposition_period_s, loiter_m, turn_m)
        warnings += check_wind(who, v.params, sitl.wind_speed_m_s, bank_limit_rad, agent.turn_efficiency,
                               scenario.heading_law)
    if traffic is not None and ("traffic" in scenario.sections or scenario.intruders):
        warnings += check_speed_bound(traffic.max_speed_m_s, scenario.gains().kappa_alpha_m_s)
    if firmware and scenario.intruders:
        warnings.append(Violation("intruders_not_flown", (
            f"[[intruders]]: {len(scenario.intruders)} intruder(s) are flown by our SITL's ADS-B list only; the "
            "ArduPlane SITL firmware reports the traffic of its own simulated receiver (SIM_ADSB_COUNT, ADSB_TYPE)"),
            severity="warn"))
    return SwarmSections(agent, radio, sitl, security, tuple(warnings))


def simulated_envelope(autopilot: str, agent: AgentSettings, speed_m_s: float) -> Envelope:
    """The envelope the simulated autopilot will report at the agent's start-up: the firmware's
    defaults (plane.parm's, ``arduplane_params.csv``), or what ``sitl_command`` gives our SITL
    (the agent's bank limit, ``OUR_AIRSPEED_RANGE``)."""
    if autopilot == "arduplane":
        values = {name: value for name, _, value in firmware_params()}
        fields = dict(arduplane.ENVELOPE_PARAMS)
        return Envelope(values[fields["bank_limit_deg"]], values[fields["airspeed_min_m_s"]],
                        values[fields["airspeed_max_m_s"]], values[fields["stall_prevention"]] != 0,
                        arduplane.ENVELOPE_PARAMS)
    low, high = OUR_AIRSPEED_RANGE
    return Envelope(agent.bank_limit_deg, low * speed_m_s, high * speed_m_s, True, arduplane.ENVELOPE_PARAMS)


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
    lead_s: float = 4.0  # wall seconds between launch and simulated time 0, for every process to start
    progress: bool = True
    python: str = sys.executable
    aircraft_per_sitl: int = 1  # > 1: aircraft of one speed share a SITL process (each keeps its endpoint)
    agents_per_process: int = 1  # > 1: agents share a process, a Zenoh session and a thread (sim_bridge/agents/agent_host.py)
    autopilot: str | None = None  # one of AUTOPILOTS; None: the scenario's [sitl] autopilot
    arduplane: Path | None = None  # the ArduPlane SITL binary, for autopilot "arduplane"
    zenoh_router: str | None = None  # a router's listen endpoint: every session is its client (tls/: with access control)
    faults: tuple = ()  # sim_bridge.swarm.faults.Fault, injected at their simulated times
    backend: str = "local"  # "local": every process here; "dask": on a Dask cluster's workers (sim_bridge/cluster)
    scheduler: str | None = None  # dask: a running scheduler's address; None: a local cluster of ``nodes`` workers
    nodes: int | None = None  # dask: how many workers fly aircraft (None: every worker; 2 for a local cluster)
    launcher_silence_s: float | None = None  # dask: wall seconds without the launcher's heartbeat before a node stops (None: 30)
    mavlink_signing: bool = True  # each agent and its autopilot sign with a key of their own (swarm/mavlink_keys.py)

