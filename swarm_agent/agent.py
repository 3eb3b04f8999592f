"""The agent's loop: telemetry -> controller -> setpoint; own state -> peers; peers -> table.

One tick per position sample from the autopilot (requested at the control rate), so the
control period and every dt come from the autopilot's clock and ``--speedup`` just works.

Failsafes (each logged once per transition, counted in ``stats()``):

* autopilot link lost (no heartbeat for ``heartbeat_timeout_s``): keep publishing the last known
  state flagged AUTOPILOT_LINK_LOST (its old timestamp makes peers treat us as a ghost at our
  last position), reconnect;
* own telemetry stale (no position for ``telemetry_timeout_s``): stop commanding, so the
  autopilot's own GUIDED timeout takes over; publish flagged TELEMETRY_STALE;
* the agent stops (dies, hangs): while it commands it keeps its autopilot's GUIDED target point
  under the aircraft (``loiter_point``), so that when the setpoints lapse the aircraft loiters
  there; its peers' ghost of it is that point;
* operator handoff: the mode leaves GUIDED, or the GUIDED target point is moved by someone else
  (a ground station's go-to, GUIDED entered again): stop commanding at once, keep publishing
  with NOT_COMMANDING and our *vehicle* position as the auxiliary, so that peers avoid where the
  aircraft really is, and command again only when handed back (``DO_GUIDED_MASTER`` naming the
  agent, sent to its component; docs/mavlink.md, "Operator handoff"). Then the auxiliary is
  placed anew (Remark 4.1), unless that would put it within r^alpha of a neighbour's, in which
  case the agent waits; speed and altitude are asked for again at every engagement, since the
  autopilot forgets them at each mode change;
* silent peers become ghosts in the neighbour table (``swarm_agent.core.neighbours``), never dropped.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from swarm_agent.autopilots.base import (
    Answer, Autopilot, AutopilotError, CompanionStatus, Envelope, Intent, OperatorCommand, SetpointLoss,
)
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.config.scenario import Scenario
from swarm_agent.core.clock_watch import ClockWatch
from swarm_agent.core.control import ControlOutput, advance_auxiliary, control_step, initial_aux_position
from swarm_agent.core.frames import (
    SLOW_GROUND_SPEED_M_S,
    bank_for_course_rate,
    bank_for_turn_rate,
    max_turn_rate_for_bank_limit,
    stall_prevention_bank_limit_rad,
    turn_radius_for_bank,
)
from swarm_agent.core.neighbours import NeighbourTable, check_ghost_margin, ghost_stray_m
from swarm_agent.core.margins import Conditions, MarginSettings, check_margins, margins
from swarm_agent.core.params import ControlGains, SwarmGeometry
from swarm_agent.core.stream_rate import StreamRateWatch
from swarm_agent.core.intruders import (
    ALERT_REASONS,
    IntruderAlert,
    check_speed_bound,
    guarantee_speed_m_s,
    step_tolerance_m,
)
from swarm_agent.core.intruders import alerts as intruder_alerts
from swarm_agent.core.intruders import links as intruder_links
from swarm_agent.core.traffic import TrafficSettings, TrafficTable
from swarm_agent.core.missions import track_from_items
from swarm_agent.core.trajectories import DesiredTracks, Trajectory
from swarm_agent.core.wind import WindWatch
from swarm_agent.loiter_point import LoiterPoint
from swarm_agent.messages import PeerState, PeerStatus, Setpoint, Telemetry
from swarm_agent.peer_filter import DirectDelivery, PeerFilter
from swarm_agent.requests import Requests
from swarm_agent.timing import TickTimer

log = logging.getLogger(__name__)


# An intruder alert that clears and comes back within this many seconds is the same alert: one
# STATUSTEXT, not one per flicker (an auxiliary held at a_I crosses it back and forth).
ALERT_CLEAR_S = 5.0


@dataclass
class Tick:
    """One tick between ``Agent.begin_tick`` and ``Agent.end_tick``: the sample, when it was
    received and when the tick's computing started (wall), and when commanding the controller's
    arguments for our one row (``control_step``'s, intruders last) with the traffic they hold."""

    telemetry: Telemetry
    received_wall_s: float
    started_wall_s: float
    row: tuple | None = None
    traffic: object = None
    samples: int = 1  # positions read in this loop turn, the newest flown
    setpoint: Setpoint | None = None  # once sent


class Phase(enum.Enum):
    WAITING = "waiting for GUIDED"
    ENGAGED = "engaged"
    NOT_COMMANDING = "not commanding (operator mode)"
    TELEMETRY_STALE = "telemetry stale"
    LINK_LOST = "autopilot link lost"
    CLOCK_FAULT = "clock fault (every peer beyond the signed-state window)"


def check_turn_rate_reachable(scenario: Scenario, vehicle_id: int, settings: AgentSettings) -> None:
    """omega-bar must be flyable: eta g tan(bank limit) / V >= omega-bar, else refuse to start."""
    p = scenario.vehicle(vehicle_id).params
    reachable = float(max_turn_rate_for_bank_limit(math.radians(settings.bank_limit_deg), p.speed_m_s,
                                                   settings.turn_efficiency))
    if p.turn_rate_limit_rad_s > reachable * (1 + 1e-9):
        raise ConfigError([Violation(
            "turn_rate_reachable",
            f"vehicles[id={vehicle_id}]: omega_bar={p.turn_rate_limit_rad_s:.4g} rad/s needs more than the "
            f"bank limit allows at v={p.speed_m_s:g} m/s: {settings.turn_efficiency:g} g tan({settings.bank_limit_deg:g} deg)/v "
            f"= {reachable:.4g} rad/s",
        )], "agent start-up")


def check_envelope(scenario: Scenario, vehicle_id: int, settings: AgentSettings, envelope: Envelope) -> None:
    """The autopilot's own limits against what the agent will ask of it: the agent's bank limit
    within the autopilot's, the airspeed inside its range, and omega-bar reachable at the bank
    stall prevention leaves at that airspeed. Refuses to start, naming the autopilot's parameter."""
    p = scenario.vehicle(vehicle_id).params
    v, where = p.speed_m_s, f"vehicles[id={vehicle_id}]"
    problems = []
    if settings.bank_limit_deg > envelope.bank_limit_deg:
        problems.append(Violation("autopilot_bank_limit", (
            f"agent.bank_limit_deg = {settings.bank_limit_deg:g} exceeds the autopilot's "
            f"{envelope.name('bank_limit_deg')} = {envelope.bank_limit_deg:g}")))
    if not envelope.airspeed_min_m_s <= v <= envelope.airspeed_max_m_s:
        problems.append(Violation("autopilot_airspeed", (
            f"{where}: speed {v:g} m/s is outside the autopilot's {envelope.name('airspeed_min_m_s')} = "
            f"{envelope.airspeed_min_m_s:g} .. {envelope.name('airspeed_max_m_s')} = {envelope.airspeed_max_m_s:g} m/s")))
    elif envelope.stall_prevention and not problems:  # the agent's own bank limit is reachable
        allowed_deg = math.degrees(stall_prevention_bank_limit_rad(v, envelope.airspeed_min_m_s))
        bank_deg = min(settings.bank_limit_deg, allowed_deg)
        reachable = float(max_turn_rate_for_bank_limit(math.radians(bank_deg), v, settings.turn_efficiency))
        if p.turn_rate_limit_rad_s > reachable * (1 + 1e-9):
            problems.append(Violation("autopilot_turn_rate", (
                f"{where}: omega_bar={p.turn_rate_limit_rad_s:.4g} rad/s needs more bank than the autopilot's "
                f"{envelope.name('stall_prevention')} leaves at v={v:g} m/s with {envelope.name('airspeed_min_m_s')} = "
                f"{envelope.airspeed_min_m_s:g}: {allowed_deg:.1f} deg, {reachable:.4g} rad/s")))
    if problems:
        raise ConfigError(problems, "agent start-up")


# Two peers close in on each other between cell updates (one per publication, on each side):
# the margin is what both close at top speed in this long, or in two publication periods if
# that is longer.
PEER_AREA_MARGIN_S = 1.0


def check_peer_area_cells(scenario: Scenario, settings: AgentSettings, range_m: float | None = None) -> None:
    """Area cells must not cut what the radio hears: side >= range + two top speeds x margin."""
    cell_m = settings.peer_area_cell_m
    if not cell_m:
        return
    range_m = scenario.geometry.comm_range_m if range_m is None else range_m
    fastest = max(v.params.speed_m_s for v in scenario.vehicles)
    margin_s = max(PEER_AREA_MARGIN_S, 2.0 / settings.publish_rate_hz)
    needed = range_m + 2.0 * fastest * margin_s
    if cell_m < needed:
        raise ConfigError([Violation(
            "peer_area_cell",
            f"agent.peer_area_cell_m: {cell_m:g} m would miss peers in range: needs at least the range "
            f"{range_m:g} m + 2 x {fastest:g} m/s x {margin_s:g} s = {needed:g} m",
        )], "agent start-up")


HEARTBEAT_PERIOD_S = 1.0  # wall clock
MAX_TICK_PERIODS = 10  # control periods of the autopilot's time between two samples flown, at most
_COMPANION_STATUS = {Phase.WAITING: CompanionStatus.STANDBY, Phase.NOT_COMMANDING: CompanionStatus.STANDBY,
                     Phase.ENGAGED: CompanionStatus.ACTIVE, Phase.TELEMETRY_STALE: CompanionStatus.CRITICAL,
                     Phase.LINK_LOST: CompanionStatus.CRITICAL, Phase.CLOCK_FAULT: CompanionStatus.CRITICAL}


def control_geometry(scenario: Scenario, settings: AgentSettings) -> SwarmGeometry:
    """The radii the controller flies with: the scenario's, or with ``[margins] apply`` inflated
    for the agent's control period, its autopilot's turn response and the oldest peer state it
    uses before the peer is a ghost (``core.margins``). Refused (ConfigError) when they leave
    no band between r^alpha' and R^alpha'."""
    found = _margins_flown(scenario, settings)
    return scenario.geometry if found is None else found.geometry


def offset_bound_m(scenario: Scenario, settings: AgentSettings, vehicle_id: int) -> float:
    """How far the aircraft may be from its auxiliary: r_B, or with ``[margins] apply`` r_B'."""
    found = _margins_flown(scenario, settings)
    if found is None:
        return scenario.vehicle(vehicle_id).params.r_b_m
    return found.r_b_m[[v.id for v in scenario.vehicles].index(vehicle_id)]


def _margins_flown(scenario: Scenario, settings: AgentSettings):
    margin = MarginSettings.from_dict(dict(scenario.sections.get("margins", {})))
    if not margin.apply:
        return None
    found = margins(scenario.geometry, scenario.gains(),
                    Conditions(1.0 / settings.control_rate_hz, settings.turn_response_s, 0.0, settings.peer_stale_after_s),
                    scenario.heading_law)
    problems = check_margins(found)
    if problems:
        raise ConfigError(problems, "[margins]")
    return found


class Agent:
    """One aircraft's agent: the paper's controller flown beside its autopilot, its state shared
    with its peers (docs/architecture.md, "Data flow" and "One agent tick").

    **What it owns.** The autopilot (``Autopilot``; ArduPlane over MAVLink, docs/mavlink.md), the
    peer link (``PeerLink``, docs/zenoh.md) and the peer filter in front of its neighbour table
    (``NeighbourTable``: staleness, ghosts); the target z^o and the auxiliary z^alpha (eq. 8), the
    desired track z^d (``DesiredTracks``: the scenario's, or the autopilot's mission, docs/mavlink.md
    "Missions"), the gains and the radii it flies with (``control_geometry``: the scenario's, or
    inflated by ``[margins]``, docs/controller.md §10); the commands sent without waiting
    (``Requests``), the GUIDED target point kept under the aircraft (``LoiterPoint``), the wind
    watch (docs/controller.md §9), the tick timing and the counters (``stats()``).

    **Phases** (``Phase``; each change logged once and counted ``phase_<name>``, sent to the
    autopilot in the companion HEARTBEAT and to the peers as status flags): WAITING for GUIDED;
    ENGAGED, commanding; NOT_COMMANDING, handed off to an operator until handed back;
    TELEMETRY_STALE; LINK_LOST; CLOCK_FAULT, holding while every peer heard is beyond our window
    (``core.clock_watch``). Speed and altitude are asked for at every engagement.

    **Start-up** (``start``, docs/mavlink.md "Start-up"): a heartbeat, the streams, the mission
    as the track where the scenario says so, the autopilot's envelope (``check_envelope``) and
    what the aircraft does should the agent fall silent (the ghost margin); then GUIDED, arming,
    speed and altitude as ``[agent] engage`` and ``arm`` say.

    **The loop** (``run_once``, driven by ``swarm_agent/daemon.py``): read the autopilot, drain
    the peers into the table, answer operator commands, tick on the newest position, watch the
    stream rate, run the failsafes, publish while silent, heartbeat once a wall second.

    **A tick** (``on_telemetry``): take the sample (wind, the autopilot's clock, gaps); follow
    the mode (hand off out of GUIDED; after an outage resume the same auxiliary within r_B,
    Theorem 4.1; else engage with z^alpha placed by Remark 4.1, docs/controller.md §5); advance
    z^o, z^alpha by forward Euler over the autopilot's dt (``control.advance_auxiliary``); one
    row of ``control_step`` (eqs. 9 or 23 and 12-13, then the heading law, eqs. 14-17,
    docs/controller.md §3-4); the course rate as a bank in the reported wind (docs/mavlink.md
    "Wind"); the loiter point; our state published at the publish rate. Every dt is the
    autopilot's; failsafe timers run on the wall clock.

    **Failsafes** (the module's docstring; timings in docs/mavlink.md "Failsafe timings"): the
    link lost (LINK_LOST, the last state published, reconnection by ``daemon.Reconnection``);
    own telemetry stale (TELEMETRY_STALE, no more setpoints); the agent itself stopping (the
    loiter point, docs/mavlink.md "When the agent stops"); an operator handoff (NOT_COMMANDING,
    docs/mavlink.md "Operator handoff"); silent peers (ghosts, docs/zenoh.md "Neighbour table");
    our own clock off (CLOCK_FAULT, no more setpoints: our aircraft becomes the ghost the peers
    already take it for, docs/zenoh.md "Clock faults").
    """

    def __init__(self, scenario: Scenario, vehicle_id: int, settings: AgentSettings,
                 autopilot: Autopilot, peers, peer_filter: PeerFilter | None = None,
                 wall_clock=time.monotonic, controller=None):
        check_turn_rate_reachable(scenario, vehicle_id, settings)
        spec = scenario.vehicle(vehicle_id)
        self.scenario = scenario
        self.vehicle_id = vehicle_id
        self.settings = settings
        self.autopilot = autopilot
        self.peers = peers
        self.peer_filter = peer_filter or DirectDelivery()
        self.wall = wall_clock
        # control_step, or what takes and returns the same (agent_host: its compiled laws)
        self.controller = controller or control_step
        self.gains = ControlGains.of([spec.params])
        # None until start() has the autopilot's mission, when the scenario says the track is that
        self.tracks = DesiredTracks([spec.trajectory]) if spec.trajectory is not None else None
        self.table = NeighbourTable(vehicle_id, scenario.geometry.comm_range_m, settings.peer_stale_after_s)
        self.clock_watch = ClockWatch()
        # ADS-B traffic beside the peers; the swarm's own addresses are peers, not traffic
        traffic = TrafficSettings.from_dict(dict(scenario.sections.get("traffic", {})))
        self.traffic = TrafficTable(traffic, {v.icao_address for v in scenario.vehicles if v.icao_address is not None})
        self.geometry = control_geometry(scenario, settings)
        # the intruder rule (core.intruders): a_I, h_I for our r_B (r_B' with margins), Theorem 13.1's
        # bound for the swarm's types
        self._intruder_radii = traffic.radii(scenario.geometry, np.array([offset_bound_m(scenario, settings, vehicle_id)]))
        self._intruder_bound_m_s = guarantee_speed_m_s(scenario.gains().kappa_alpha_m_s)
        self.alerts: list[IntruderAlert] = []  # this tick's
        self._alerted: dict[tuple[int, str], float] = {}  # (address, reason) -> when last raised, swarm time
        g = self.gains
        self._alert_tolerance_m = step_tolerance_m(
            float(g.desired_speed_m_s[0] + g.kappa_o_m_s[0] + g.kappa_alpha_m_s[0]), self._intruder_bound_m_s,
            1.0 / settings.control_rate_hz)
        if "traffic" in scenario.sections:  # traffic believed faster than the rule guarantees: warned, not refused
            for w in check_speed_bound(traffic.max_speed_m_s, scenario.gains().kappa_alpha_m_s):
                log.warning("vehicle %d: %s", vehicle_id, w)
        self.timer = TickTimer(1.0 / settings.control_rate_hz)
        self.counters: Counter[str] = Counter()
        self.phase = Phase.WAITING
        self.mission_start_s = settings.mission_start_s
        self.telemetry: Telemetry | None = None
        self.telemetry_wall_s: float | None = None
        self._drained_wall_s = -math.inf  # when the last poll left the link empty
        self.target = self.aux = None  # z^o, z^alpha: (1, 2) once engaged
        self.last_output = None
        self._turn_rate_error_sq_sum, self._turn_rate_error_n = 0.0, 0  # measured - commanded, per tick
        self.seq = 0
        self._last_publish_s = -math.inf
        self._silent_publish_wall_s = -math.inf  # last publication while link lost or telemetry stale
        self.requests = Requests(autopilot, self.counters, wall_clock, vehicle_id)  # sent without waiting
        self._heartbeat_wall_s = -math.inf
        self._position_rate = StreamRateWatch(settings.control_rate_hz)
        self._stream_slow = False
        self._started_wall_s = wall_clock()
        # GUIDED is ours to command: at start-up (the agent selects it, or waits for it); lost at
        # an operator handoff until handed back
        self.authority = True
        self.loiter = LoiterPoint(settings.reposition_period_s, fresh_s=max(1.5 / settings.control_rate_hz, 0.1))
        self._setpoint_loss: SetpointLoss | None = None  # what the autopilot does once setpoints stop (start-up)
        self._ghost_radius: tuple[float, SetpointLoss, float] | None = None  # (wind m/s, loss, radius m) last computed
        self.wind = WindWatch(f"vehicle {vehicle_id}", spec.params, math.radians(settings.bank_limit_deg),
                              settings.turn_efficiency, heading_law=scenario.heading_law)

    # --- phases ------------------------------------------------------------------------

    def _enter(self, phase: Phase, why: str) -> None:
        if phase is not self.phase:
            log.warning("vehicle %d: %s -> %s (%s)", self.vehicle_id, self.phase.value, phase.value, why)
            self.counters[f"phase_{phase.name.lower()}"] += 1
            self.phase = phase
            if phase is Phase.ENGAGED:
                self.requests.want("speed_altitude", self.autopilot.speed_and_altitude_requests(
                    float(self.gains.speed_m_s[0]), self.settings.altitude_m))
            else:  # asked again at the next engagement
                self.requests.drop("speed_altitude")

    @property
    def commanding(self) -> bool:
        return self.phase is Phase.ENGAGED

    def status(self) -> PeerStatus:
        flags = PeerStatus.NOMINAL
        if self.phase is Phase.TELEMETRY_STALE:
            flags |= PeerStatus.TELEMETRY_STALE
        if self.phase is Phase.LINK_LOST:
            flags |= PeerStatus.AUTOPILOT_LINK_LOST
        if self.phase is Phase.CLOCK_FAULT:
            flags |= PeerStatus.CLOCK_FAULT
        if self.phase in (Phase.NOT_COMMANDING, Phase.WAITING):
            flags |= PeerStatus.NOT_COMMANDING
        if self.last_output is not None and self.commanding and bool(self.last_output.avoiding[0]):
            flags |= PeerStatus.AVOIDING
        if self.alerts and self.commanding:
            flags |= PeerStatus.INTRUDER_ALERT
        return flags

    # --- inputs ------------------------------------------------------------------------

    def ingest_peers(self) -> None:
        received = self.peers.poll(self.swarm_now_s() if self.telemetry is not None else None)
        wall = self.wall()
        for state, _ in received:
            self.clock_watch.observe(state.vehicle_id, True, wall)
        for state in self.peers.out_of_window():  # each newer than any admitted from its vehicle
            self.clock_watch.observe(state.vehicle_id, False, wall)
        if self.telemetry is None:  # no time base of our own yet to judge their age by
            self.counters["peer_states_before_own_time"] += len(received)
            self.peers.events()
            return
        now = self.swarm_now_s()
        for state, _ in received:
            self.peer_filter.offer(state, self.telemetry, now)
        for state in self.peer_filter.release(now):
            self.table.update(state, now)
        for kind, vid in self.peers.events():
            if kind == "departed":
                self.table.departed(vid, now)

    def ingest_traffic(self) -> None:
        """The autopilot's ADS-B reports into the traffic table, judged against our own position
        and altitude and our neighbours' positions (core.traffic)."""
        reports = self.autopilot.traffic_reports()
        if not reports:
            return
        if self.telemetry is None:
            self.counters["traffic_before_own_time"] += len(reports)
            return
        now = self.swarm_now_s()
        view = self.table.neighbours(now, self.telemetry.position_m)
        peers = {int(vid): (float(x), float(y)) for vid, (x, y) in zip(view.vehicle_ids, view.position_m)}
        own_altitude_m = self.scenario.origin.alt_m + self.settings.altitude_m
        for report in reports:
            self.traffic.offer(report, now, self.telemetry.position_m, own_altitude_m, peers)

    def swarm_now_s(self) -> float:
        """Our best estimate of the swarm time now: last sample time plus wall time since."""
        if self.telemetry is None:
            return 0.0
        return self.telemetry.swarm_time_s + (self.wall() - self.telemetry_wall_s) * self.timer.speedup

    def check_failsafes(self) -> None:
        if not self.autopilot.link_alive:
            if self.telemetry is not None or self.phase is not Phase.WAITING:
                refused = self.autopilot.counters["bad_signature"]  # e.g. the autopilot was given another key
                self._enter(Phase.LINK_LOST, f"no heartbeat for {self.settings.heartbeat_timeout_s:g} s"
                            + (f" ({refused} frames so far failed our signing key)" if refused else ""))
            return
        if self.phase is Phase.LINK_LOST:  # until positions flow again the state is stale
            self._enter(Phase.TELEMETRY_STALE if self.aux is not None else Phase.WAITING, "heartbeat back")
        self.requests.follow_up()
        stale_for = None if self.telemetry_wall_s is None else self.wall() - self.telemetry_wall_s
        if stale_for is not None and stale_for > self.settings.telemetry_timeout_s and self.phase is Phase.ENGAGED:
            self._enter(Phase.TELEMETRY_STALE, f"no position for {stale_for:.2f} s")

    # --- one tick ----------------------------------------------------------------------

    def on_telemetry(self, telemetry: Telemetry, received_wall_s: float) -> Setpoint | None:
        """One tick on a new position sample: take it in; follow the mode (hand off, resume,
        engage); if commanding, advance z^o and z^alpha, run the controller, send the setpoint
        and keep the loiter point under the aircraft; share our state; time the tick. The
        setpoint sent, or None when not commanding."""
        tick = self.begin_tick(telemetry, received_wall_s)
        return None if tick.row is None else self.end_tick(tick, self.controller(*tick.row))

    def begin_tick(self, telemetry: Telemetry, received_wall_s: float) -> Tick:
        """``on_telemetry`` up to the controller: the tick, with the controller's arguments for
        our one row when commanding (``Tick.row``), our state shared already when not."""
        previous = self._take_sample(telemetry, received_wall_s)
        if not self._commands_this_tick(telemetry):
            self._publish(telemetry)
            return Tick(telemetry, received_wall_s, self.wall())
        started = self.wall()
        self._advance_auxiliary(previous, telemetry)
        return Tick(telemetry, received_wall_s, started, *self._control_row(telemetry))

    def end_tick(self, tick: Tick, out: ControlOutput) -> Setpoint:
        """``on_telemetry`` from the controller's output ``out`` for ``tick.row`` on: the setpoint
        (``send_setpoint``, unless sent already), then the loiter point and our state."""
        setpoint = tick.setpoint if tick.setpoint is not None else self.send_setpoint(tick, out)
        self._keep_loiter_point(tick.telemetry)
        self._publish(tick.telemetry)
        return setpoint

    def send_setpoint(self, tick: Tick, out: ControlOutput) -> Setpoint:
        """The controller's output for ``tick.row`` taken in and its setpoint sent: where the
        tick's telemetry-to-setpoint time ends (kept in ``Tick.setpoint``)."""
        telemetry = tick.telemetry
        self.last_output = out
        self._raise_alerts(telemetry.swarm_time_s, [] if tick.row[-1] is None else intruder_alerts(
            tick.traffic.icao_address, tick.row[-1], out.sidestep, self.aux, tick.traffic.velocity_known,
            tolerance_m=self._alert_tolerance_m, reach_m=self.scenario.geometry.comm_range_m))
        tick.setpoint = self._setpoint(telemetry, float(out.turn_rate_rad_s[0]))
        self.autopilot.send_setpoint(tick.setpoint)
        sent = self.wall()
        self.timer.record(compute_s=sent - tick.started_wall_s, latency_s=sent - tick.received_wall_s)
        return tick.setpoint

    def _take_sample(self, telemetry: Telemetry, received_wall_s: float) -> Telemetry | None:
        """The sample becomes the newest: its wind is watched against the margin, and the gap
        since the previous one times the autopilot's clock and may be an outage. The previous
        sample (None: this is the first)."""
        previous = self.telemetry
        self.telemetry, self.telemetry_wall_s = telemetry, received_wall_s
        for w in self.wind.observe(math.hypot(*telemetry.wind_en_m_s)):
            self.counters["wind_beyond_margin"] += 1
            log.warning("%s", w)
        if previous is not None:
            self.timer.observe_clock(telemetry.swarm_time_s - previous.swarm_time_s, received_wall_s)
            self._watch_gap(telemetry.swarm_time_s - previous.swarm_time_s)
        return previous

    def _watch_gap(self, gap_s: float) -> None:
        """Engaged, a gap in the autopilot's time longer than the telemetry timeout is an outage."""
        outage_s = max(MAX_TICK_PERIODS / self.settings.control_rate_hz,
                       self.settings.telemetry_timeout_s * self.timer.speedup)
        if self.phase is Phase.ENGAGED and gap_s > outage_s:
            # the agent was away (frozen, starved) for longer than its telemetry timeout while
            # the autopilot flew on: an outage, however fresh this sample looks on the wall clock
            self.counters["telemetry_gaps"] += 1
            self._enter(Phase.TELEMETRY_STALE, f"{gap_s:.2f} s of the autopilot's time since the last position")

    def _commands_this_tick(self, telemetry: Telemetry) -> bool:
        """Follow the mode: out of GUIDED, hand off; in GUIDED and not engaged, resume or engage;
        a GUIDED target point moved by someone else, hand off. Whether the agent commands now."""
        if not telemetry.guided:
            # fresh telemetry also ends TELEMETRY_STALE: out of GUIDED that is an operator's
            # handoff, not stale telemetry any more
            if self.phase in (Phase.ENGAGED, Phase.TELEMETRY_STALE, Phase.CLOCK_FAULT):
                self._hand_off(f"mode is {telemetry.mode_name}")
            self.target = self.aux = None
        elif self._clock_faulted():
            return False
        elif self.phase is not Phase.ENGAGED and not self._resume(telemetry) and not self._engage(telemetry):
            return False
        if self.aux is None:
            return False
        if not self.loiter.observe(self.autopilot.guided_target):
            self._hand_off("its GUIDED target point was moved by someone else")
            return False
        return True

    def _clock_faulted(self) -> bool:
        """Every peer heard within ``peer_stale_after_s`` (swarm seconds, on the wall clock at
        the observed speed-up) sent its latest state beyond our window: hold, commanding nothing,
        while that lasts (``core.clock_watch``)."""
        recent_wall_s = self.settings.peer_stale_after_s / max(self.timer.speedup, 1e-3)
        if not self.clock_watch.faulted(self.wall(), recent_wall_s):
            return False
        if self.phase in (Phase.ENGAGED, Phase.TELEMETRY_STALE):
            self._enter(Phase.CLOCK_FAULT, f"every peer heard in the last {self.settings.peer_stale_after_s:g} s "
                                           "sent its states beyond our signed-state window: our clock is off")
            self.autopilot.send_alert("swarm: clock off, peers refused; loitering")
        return True

    def _advance_auxiliary(self, previous: Telemetry | None, telemetry: Telemetry) -> None:
        """z^o and z^alpha forward by the previous tick's u^o, u^alpha over the autopilot's dt
        (``control.advance_auxiliary``), and the turn rate flown against the one commanded; a dt
        out of range is counted and nothing moves."""
        if previous is None or self.last_output is None:
            return
        dt = telemetry.swarm_time_s - previous.swarm_time_s
        if 0.0 < dt < MAX_TICK_PERIODS / self.settings.control_rate_hz:
            self.target, self.aux = advance_auxiliary(self.target, self.aux, self.last_output, dt)
            error = telemetry.turn_rate_rad_s - float(self.last_output.turn_rate_rad_s[0])
            self._turn_rate_error_sq_sum += error * error
            self._turn_rate_error_n += 1
        else:
            self.counters["bad_dt"] += 1

    def _control_row(self, telemetry: Telemetry) -> tuple[tuple, object]:
        """``control_step``'s arguments for our one row (z^d and its rate at the mission's t, the
        neighbours in view, the intruders last), and the traffic they were taken from."""
        t = telemetry.swarm_time_s - self.mission_start_s
        desired, desired_dot = self.tracks.evaluate(t)
        view = self.table.neighbours(telemetry.swarm_time_s, telemetry.position_m)
        traffic, intruders = self._intruders(telemetry.swarm_time_s)
        return (np.array([telemetry.position_m]), np.array([telemetry.course_ccw_from_east_rad]), self.target,
                self.aux, desired, desired_dot, np.zeros(len(view.vehicle_ids), dtype=np.intp), view.aux_position_m,
                self.gains, self.geometry, self.scenario.law, np.array([telemetry.ground_speed_m_s]),
                self.scenario.heading_law, intruders), traffic

    def _intruders(self, now_s: float):
        """(the tracks predicted to ``now_s``, their intruder links for our one row; None without any)."""
        traffic = self.traffic.intruders(now_s)
        if not len(traffic.icao_address):
            return traffic, None
        inner, outer = self._intruder_radii
        return traffic, intruder_links(np.zeros(len(traffic.icao_address), dtype=np.intp), traffic.position_m,
                                       traffic.velocity_en_m_s, traffic.velocity_known, inner, outer,
                                       self._intruder_bound_m_s, self.traffic.settings.lookahead_s)

    def _inside_an_intruders_barrier(self, aux_m: np.ndarray, now_s: float) -> bool:
        """Whether ``aux_m`` is within a_I of a track the barrier holds (known velocity within the bound)."""
        _, intruders = self._intruders(now_s)
        if intruders is None:
            return False
        d = np.hypot(*(intruders.position_m - aux_m).T)
        return bool(np.any(intruders.barrier & (d <= intruders.inner_m)))

    def _raise_alerts(self, now_s: float, alerts: list[IntruderAlert]) -> None:
        """This tick's intruder alerts: each new one logged, counted and sent to the ground station
        once; an alert that clears and comes back within ``ALERT_CLEAR_S`` is the same alert."""
        self.alerts = alerts
        for key in [k for k, raised_s in self._alerted.items() if now_s - raised_s > ALERT_CLEAR_S]:
            del self._alerted[key]  # cleared: a flood of addresses leaves nothing behind
        for alert in alerts:
            key = (alert.icao_address, alert.reason)
            if not now_s - self._alerted.get(key, -math.inf) <= ALERT_CLEAR_S:
                self.counters[f"intruder_alert_{alert.reason}"] += 1
                log.warning("vehicle %d: intruder %06X %s: %.0f m from our auxiliary, closest %.0f m in %.0f s",
                            self.vehicle_id, alert.icao_address, alert.reason, alert.distance_m, alert.miss_m,
                            alert.time_to_cpa_s)
                self.autopilot.send_alert(alert.text())
            self._alerted[key] = now_s

    def _resume(self, telemetry: Telemetry) -> bool:
        """After a telemetry, link or clock outage in GUIDED: carry on with the same auxiliary if the
        aircraft is still within r_B of it (Theorem 4.1's invariant holds); otherwise re-engage."""
        if self.aux is None or self.phase not in (Phase.TELEMETRY_STALE, Phase.LINK_LOST, Phase.CLOCK_FAULT):
            return False
        if not self.loiter.observe(self.autopilot.guided_target):  # someone took over meanwhile
            self._hand_off("its GUIDED target point was moved by someone else")
            return False
        offset = float(np.hypot(*(self.aux[0] - np.asarray(telemetry.position_m))))
        if offset > float(self.gains.r_b_m[0]):
            return False
        self.last_output = None  # no integration across the outage
        self._enter(Phase.ENGAGED, f"telemetry back, aircraft {offset:.1f} m from its auxiliary")
        return True

    def _engage(self, telemetry: Telemetry) -> bool:
        """Place z^alpha per Remark 4.1 at the aircraft's current state and start commanding."""
        if not self.authority:
            return False
        position = np.array([telemetry.position_m])
        aux, matched = initial_aux_position(position, np.array([telemetry.course_ccw_from_east_rad]), self.gains,
                                            self.scenario.heading_law)
        view = self.table.neighbours(telemetry.swarm_time_s, telemetry.position_m)
        if len(view.vehicle_ids):
            d = np.hypot(*(view.aux_position_m - aux[0]).T)
            if d.min() <= self.geometry.r_alpha_m:
                self.counters["engage_blocked"] += 1
                return False
        if self._inside_an_intruders_barrier(aux[0], telemetry.swarm_time_s):  # Theorem 13.1's premise
            self.counters["engage_blocked_intruder"] += 1
            return False
        self.aux, self.target = aux, aux.copy()
        self.last_output = None
        self.loiter.restart()
        if self.mission_start_s is None:
            self.mission_start_s = telemetry.swarm_time_s
        if not matched[0]:
            self.counters["initial_heading_unmatched"] += 1
            log.warning("vehicle %d: heading %.3f rad is beyond Remark 4.1's reach at D0 = min(r_B, r_phi); "
                        "the heading loop absorbs the initial error", self.vehicle_id, telemetry.course_ccw_from_east_rad)
        self._enter(Phase.ENGAGED, "GUIDED, auxiliary placed")
        return True

    def _setpoint(self, telemetry: Telemetry, omega: float) -> Setpoint:
        """omega is a course rate: the bank that turns the ground track at it in the wind the
        autopilot reports (``frames.bank_for_course_rate``); nearly still, the scenario's speed."""
        airspeed = float(self.gains.speed_m_s[0])
        eta = self.settings.turn_efficiency
        if telemetry.ground_speed_m_s >= SLOW_GROUND_SPEED_M_S:
            bank = bank_for_course_rate(omega, telemetry.ground_velocity_en_m_s, telemetry.wind_en_m_s, eta)
        else:
            bank = float(bank_for_turn_rate(omega, airspeed, eta))
        return Setpoint(
            agent_time_ms=int((self.wall() - self._started_wall_s) * 1e3),
            turn_rate_rad_s=omega,
            bank_rad=bank,
            airspeed_m_s=airspeed,
            altitude_m=self.settings.altitude_m,
        )

    def _keep_loiter_point(self, telemetry: Telemetry) -> None:
        """Move the autopilot's GUIDED target point to where the aircraft is, once a period."""
        now = telemetry.swarm_time_s
        if not self.loiter.due(now, self.autopilot.guided_target):
            return
        requests = self.autopilot.guided_target_requests(telemetry.position_m, self.settings.altitude_m)
        try:
            self.autopilot.send_requests(requests)
        except AutopilotError as exc:  # the connection dropped in this tick: the loop reconnects
            self.counters["reposition_unsent"] += 1
            log.warning("vehicle %d: %s", self.vehicle_id, exc)
            return
        self.loiter.sent(telemetry.position_m, now)
        self.counters["repositions"] += 1

    def _hand_off(self, why: str) -> None:
        """Someone else commands the aircraft now: stop, and wait to be handed back."""
        self.authority = False
        self.counters["handoffs"] += 1
        self._enter(Phase.NOT_COMMANDING, why)
        self.target = self.aux = None

    def on_operator_command(self, command: OperatorCommand) -> None:
        """DO_GUIDED_MASTER to the agent: hand back (in GUIDED only) or take over; answered."""
        if command.intent is Intent.UNSUPPORTED:
            self.counters["operator_commands_unsupported"] += 1
            self.autopilot.answer(command, Answer.UNSUPPORTED)
            return
        if command.intent is Intent.TAKE_OVER:
            if self.authority:
                self._hand_off(f"taken over by system {command.source_system}")
            self.autopilot.answer(command, Answer.ACCEPTED)
            return
        guided = self.telemetry is not None and self.telemetry.guided
        if not guided:  # handed back into a mode the agent cannot command: select GUIDED first
            self.counters["hand_back_rejected"] += 1
            self.autopilot.answer(command, Answer.REJECTED)
            return
        if not self.authority:
            log.warning("vehicle %d: handed back by system %d", self.vehicle_id, command.source_system)
            self.counters["handed_back"] += 1
        self.authority = True
        self.autopilot.answer(command, Answer.ACCEPTED)

    def _publish(self, telemetry: Telemetry) -> None:
        if telemetry.swarm_time_s - self._last_publish_s < 0.999 / self.settings.publish_rate_hz:
            return
        self._last_publish_s = telemetry.swarm_time_s
        self.publish_state()

    def publish_state(self) -> None:
        """Share our state: auxiliary while commanding, otherwise our vehicle position."""
        tel = self.telemetry
        if tel is None:
            return
        aux = tuple(self.aux[0].tolist()) if (self.aux is not None and self.commanding) else tel.position_m
        # the point the aircraft loiters at should we fall silent, while it is one we set
        holding = self.aux is not None and self.loiter.point_m is not None
        self.seq += 1
        self.peers.publish(PeerState(
            self.vehicle_id, self.seq, tel.swarm_time_s, tel.position_m, aux,
            tel.course_ccw_from_east_rad, tel.ground_speed_m_s, self.status(),
            self.loiter.point_m if holding else None, self._ghost_radius_m(tel) if holding else 0.0,
        ))

    # --- the loop ----------------------------------------------------------------------

    def start(self, heartbeat_timeout_s: float = 30.0) -> None:
        """Connect, ask for the streams the loop needs, check the autopilot's limits and what the
        aircraft would do should the agent fall silent, and engage the way the settings say."""
        self.autopilot.wait_heartbeat(heartbeat_timeout_s)
        self.autopilot.request_streams()
        if self.tracks is None:
            self.tracks = DesiredTracks([self._autopilot_track()])
        check_envelope(self.scenario, self.vehicle_id, self.settings, self.autopilot.envelope())
        self._check_ghost_margin()
        switch = self.settings.engage == "switch"
        if switch:
            self.autopilot.engage_guided()
        if self.settings.arm and not self.autopilot.armed:
            self.autopilot.arm()
        if switch:
            # refused here, the agent does not start; every engagement asks again (ArduPlane
            # forgets them at each mode change and takes them only in GUIDED)
            self.autopilot.hold_speed_and_altitude(float(self.gains.speed_m_s[0]), self.settings.altitude_m)

    def _autopilot_track(self) -> Trajectory:
        """``mission = "autopilot"``: the autopilot's mission as the track, by the rules of any
        mission (``core.missions.track_from_items``); MissionError (a ConfigError: exit 2) when
        it is empty or breaks one, before anything is engaged."""
        mission = self.scenario.vehicle(self.vehicle_id).mission
        items = self.autopilot.mission()
        track = track_from_items(items, self.scenario.origin, mission.speed_m_s, mission.loop,
                                 f"the mission of autopilot {self.autopilot.url}")
        log.info("vehicle %d: track from the autopilot's mission, %d waypoints at %g m/s%s", self.vehicle_id,
                 len(items), mission.speed_m_s, ", looping" if mission.loop else "")
        return track

    def _check_ghost_margin(self) -> None:
        """Once silent, our aircraft flies on and then loiters, as its autopilot says, never
        tighter than its bank limit allows; our peers keep clear of its ghost with the swarm's
        margin (``check_ghost_margin``), judged here in still air."""
        loss = self._setpoint_loss = self.autopilot.setpoint_loss()
        if loss.elsewhere:
            self.counters["gcs_failsafe_action"] += 1
            log.warning("%s", Violation("gcs_failsafe_action", f"vehicle {self.vehicle_id}: {loss.elsewhere}", "warn"))
        speed, loiter_m, turn_m = self._silent_flight(0.0)
        for w in check_ghost_margin(self.scenario.geometry, float(self.scenario.gains().r_b_m.max()),
                                    f"vehicle {self.vehicle_id}", speed, loss.lapse_s,
                                    self.settings.reposition_period_s, loiter_m, turn_m):
            self.counters["ghost_margin_short"] += 1
            log.warning("%s", w)

    def _silent_flight(self, wind_m_s: float) -> tuple[float, float, float]:
        """The fastest ground speed, the loiter radius and the tightest turn over the ground of
        our aircraft once silent, in a steady wind (``core/wind.py``: the wind behind)."""
        ground_speed = float(self.gains.speed_m_s[0]) + wind_m_s
        turn_m = float(turn_radius_for_bank(math.radians(self.settings.bank_limit_deg), ground_speed,
                                            self.settings.turn_efficiency))
        return ground_speed, max(self._setpoint_loss.loiter_radius_m, turn_m), turn_m

    def _ghost_radius_m(self, telemetry: Telemetry) -> float:
        """How far from its loiter point our aircraft may get once silent, in the wind now
        (0 before start-up has read what its autopilot does)."""
        loss = self._setpoint_loss
        if loss is None:
            return 0.0
        wind_m_s = math.hypot(*telemetry.wind_en_m_s)
        known = self._ghost_radius
        if known is None or known[0] != wind_m_s or known[1] is not loss:  # the wind changes at its report's rate
            speed, loiter_m, turn_m = self._silent_flight(wind_m_s)
            radius_m = ghost_stray_m(speed, loss.lapse_s, self.settings.reposition_period_s, loiter_m, turn_m)
            known = self._ghost_radius = (wind_m_s, loss, radius_m)
        return known[2]

    def run_once(self, timeout_s: float = 0.05) -> None:
        """Wait up to ``timeout_s`` for telemetry; tick on the newest sample; run the failsafes.

        The timeout bounds how late a failsafe timer is noticed (0.5 s telemetry timeout, 3 s
        heartbeat timeout by default); telemetry, not the timeout, paces the control loop."""
        tick = self.prepare(timeout_s)
        self.conclude(tick, None if tick is None or tick.row is None else self.controller(*tick.row))

    def prepare(self, timeout_s: float) -> Tick | None:
        """``run_once`` up to the controller: the tick begun on the newest sample (None: none came)."""
        drained_wall_s = self._drained_wall_s
        samples = self.autopilot.poll(timeout_s=timeout_s)
        received = self.wall()
        self._drained_wall_s = received
        self.ingest_peers()
        self.ingest_traffic()
        for command in self.autopilot.operator_commands():
            self.on_operator_command(command)
        if not samples:
            return None
        self._count_skipped(len(samples) - 1, received - drained_wall_s)  # only the newest is flown
        tick = self.begin_tick(samples[-1], received)
        tick.samples = len(samples)
        return tick

    def _count_skipped(self, skipped: int, since_drained_s: float) -> None:
        """Positions not flown because a newer one was waiting. Those that all came within a
        control period of a read that left the link empty were sent bunched (a late autopilot,
        or a link that held them back) and are counted apart: the agent was not behind. Those
        skipped while it commanded are counted apart too: they are control periods without a
        setpoint of their own, where the others (a backlog read before it engaged) are not."""
        self.counters["samples_skipped"] += skipped
        if skipped and since_drained_s < self.timer.wall_period_s:
            self.counters["samples_arrived_together"] += skipped
        if skipped and self.commanding:
            self.counters["samples_skipped_commanding"] += skipped

    def conclude(self, tick: Tick | None, out: ControlOutput | None) -> None:
        """``run_once`` from the controller's output ``out`` for ``tick.row`` (None without one) on."""
        if tick is not None:
            if tick.row is not None:
                self.end_tick(tick, out)
            self._watch_stream_rate(tick.samples, tick.telemetry.swarm_time_s)
        self.check_failsafes()
        if self.phase in (Phase.LINK_LOST, Phase.TELEMETRY_STALE):
            self._publish_while_silent()
        self._heartbeat()

    def _watch_stream_rate(self, count: int, time_s: float) -> None:
        """Positions at under half the control rate: someone sharing the link set the streams
        lower after us (a ground station, a router); ask for ours again."""
        slow = self._position_rate.observe(count, time_s)
        if slow is None:
            return
        if slow:
            self.counters["streams_slow"] += 1
            if not self._stream_slow:
                log.warning("vehicle %d: positions at under half the control rate: asking for the streams again",
                            self.vehicle_id)
            if "stream" not in self.requests:
                self.requests.want("stream", self.autopilot.stream_requests())
        self._stream_slow = slow

    def _heartbeat(self) -> None:
        """Our own HEARTBEAT to the autopilot, once a wall-clock second."""
        now = self.wall()
        if now - self._heartbeat_wall_s >= HEARTBEAT_PERIOD_S:
            self._heartbeat_wall_s = now
            self.autopilot.send_heartbeat(_COMPANION_STATUS[self.phase])

    def _publish_while_silent(self) -> None:
        """Keep our last known state on the air at the publish rate, in wall time."""
        period_wall = 1.0 / (self.settings.publish_rate_hz * max(self.timer.speedup, 1e-3))
        now = self.wall()
        if now - self._silent_publish_wall_s >= period_wall:
            self._silent_publish_wall_s = now
            self.publish_state()

    def reconnect(self) -> None:
        """A new connection (one attempt, bounded by the autopilot's connect timeout). The loop
        does not wait here for a heartbeat: it goes on publishing and checking its failsafes,
        and asks for the streams again when a heartbeat comes back."""
        log.warning("vehicle %d: reconnecting to %s", self.vehicle_id, self.autopilot.url)
        self.counters["reconnects"] += 1
        # the streams again once the heartbeat is back, but never the mode: a pilot may have taken
        # the aircraft out of GUIDED meanwhile; the agent re-engages only if it is in GUIDED
        self.requests.want("stream", self.autopilot.stream_requests())
        self.autopilot.close()
        self.autopilot.open()

    def stats(self) -> dict:
        return {
            "vehicle_id": self.vehicle_id,
            "phase": self.phase.name,
            "counters": dict(self.counters),
            "autopilot": dict(self.autopilot.counters),
            "neighbours": self.table.stats(),
            "traffic": {"tracks": len(self.traffic.tracks), "dropped": dict(self.traffic.dropped),
                        "intruder_bound_m_s": self._intruder_bound_m_s,
                        "alerts": {r: self.counters[f"intruder_alert_{r}"] for r in ALERT_REASONS},
                        "alerting": [{k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                                      for k, v in a._asdict().items()} for a in self.alerts]},
            "peers": self.peers.stats(),
            "peer_filter": self.peer_filter.stats(),
            "timing": self.timer.summary(),
            # how the aircraft follows omega: measured turn rate against the one commanded a tick
            # before (the autopilot's roll response and the airframe's turn included)
            "turn_rate_tracking": {
                "rms_rad_s": (math.sqrt(self._turn_rate_error_sq_sum / self._turn_rate_error_n)
                              if self._turn_rate_error_n else None),
                "ticks": self._turn_rate_error_n},
        }
