"""The agent's phases and failsafes, in process: the real controller, scenario, neighbour table
and messages; fakes only at the edges (the autopilot, the peer link, the wall clock).

Swarm time is the telemetry's (the autopilot's clock), the wall clock only times out; each
test drives both by hand and runs in milliseconds.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import typing
from collections import Counter

import numpy as np
import pytest

from swarm_agent.agent import Agent, Phase, control_geometry
from swarm_agent.autopilots.base import (
    Answer,
    Autopilot,
    AutopilotError,
    CommandRequest,
    CompanionStatus,
    Envelope,
    ErrorKind,
    GuidedTarget,
    Intent,
    OperatorCommand,
    SetpointLoss,
)
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.control import aux_heading
from swarm_agent.core.frames import GRAVITY_M_S2
from swarm_agent.core.margins import Conditions, margins
from swarm_agent.messages import PeerState, PeerStatus, Setpoint, Telemetry, TrafficReport
from tests.conftest import CONFIG

SCENARIO = load_scenario(CONFIG / "sitl_headon.toml")
SPEED_M_S = 12.0  # vehicle 1 of sitl_headon.toml: eastbound from (-1500, 0), 12 m/s
R_B_M = 345.6
R_ALPHA_M = 711.2
RATE_HZ = 20.0
DT_S = 1.0 / RATE_HZ
T0_S = 1_700_000_000.0  # swarm time (UTC) of the first sample
ACCEPTED = (True, [])
DENIED = (False, ["MAV_RESULT_DENIED"])
REPOSITION = 192  # the fake's DO_REPOSITION: params (east, north) in the swarm frame


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


class FakeAutopilot:
    """The ``Autopilot`` interface, recording what the agent asks; answers as the test sets them."""

    def __init__(self, clock: FakeClock, heartbeat_timeout_s: float) -> None:
        self.clock = clock
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.heard = True  # the autopilot's heartbeats arrive with every poll
        self._heartbeat_wall_s: float | None = None
        self.counters: Counter[str] = Counter()
        self.url = "fake:autopilot"
        self.command_timeout_s = 1.5
        self.armed = True
        self.connected = True
        self.refuse: set[str] = set()  # start-up steps answered DENIED
        self.samples: list[Telemetry] = []  # what the next poll returns
        self.asked: list[str] = []  # start-up steps and connection events, in order
        self.sent: list[tuple[CommandRequest, ...]] = []  # by send_requests
        self.outcomes: dict[tuple[CommandRequest, ...], tuple[bool, list[str]]] = {}
        self.forgotten: list[tuple[CommandRequest, ...]] = []
        self.setpoints: list[Setpoint] = []
        self.heartbeats: list[CompanionStatus] = []
        self.alerts: list[str] = []  # STATUSTEXTs sent
        # the GUIDED target point, reported with every sample as the autopilot's own: where
        # GUIDED began until a reposition moves it (or a test, as a ground station's go-to)
        self.target_point_m: tuple[float, float] = (0.0, 0.0)
        self.guided_target: GuidedTarget | None = None
        self.repositions: list[tuple[float, float]] = []
        self.commands_in: list[OperatorCommand] = []
        self.traffic_in: list[TrafficReport] = []  # what the next poll's ADS-B list gives
        self.answers_out: list[tuple[OperatorCommand, Answer]] = []
        self.loss = SetpointLoss(lapse_s=3.0, loiter_radius_m=60.0)
        self.mission_items: list = []  # the autopilot's mission after home (core.missions.MissionItem)
        self.limits = Envelope(45.0, 6.0, 18.0, True, (("bank_limit_deg", "ROLL_LIMIT_DEG"),
                                                      ("airspeed_min_m_s", "AIRSPEED_MIN"),
                                                      ("airspeed_max_m_s", "AIRSPEED_MAX"),
                                                      ("stall_prevention", "STALL_PREVENTION")))

    def _step(self, name: str, command: int) -> None:
        self.asked.append(name)
        if name in self.refuse:
            raise AutopilotError(ErrorKind.REFUSED, f"{name}: autopilot answered MAV_RESULT_DENIED", command, name, 2)

    @property
    def link_alive(self) -> bool:
        last = self._heartbeat_wall_s
        return last is not None and self.clock() - last < self.heartbeat_timeout_s

    def open(self) -> None:
        self.asked.append("open")
        self.connected = True

    def close(self) -> None:
        self.asked.append("close")
        self.connected = False

    def wait_heartbeat(self, timeout_s: float) -> None:
        self.asked.append("heartbeat")

    def poll(self, timeout_s: float = 0.0) -> list[Telemetry]:
        if self.heard:
            self._heartbeat_wall_s = self.clock()
        out, self.samples = self.samples, []
        return out

    def request_streams(self) -> None:
        self._step("streams", 511)

    def engage_guided(self) -> None:
        self._step("guided", 176)

    def arm(self) -> None:
        self._step("arm", 400)

    def hold_speed_and_altitude(self, airspeed_m_s: float, altitude_m: float) -> None:
        self._step("speed_altitude", 43000)

    def setpoint_loss(self) -> SetpointLoss:
        self.asked.append("setpoint_loss")
        return self.loss

    def envelope(self) -> Envelope:
        self.asked.append("envelope")
        return self.limits

    def mission(self) -> list:
        self.asked.append("mission")
        return list(self.mission_items)

    def stream_requests(self) -> tuple[CommandRequest, ...]:
        return tuple(CommandRequest(511, (msg_id, 1e6 / RATE_HZ)) for msg_id in (33, 30, 2))

    def speed_and_altitude_requests(self, airspeed_m_s: float, altitude_m: float) -> tuple[CommandRequest, ...]:
        return (CommandRequest(43000, (0, airspeed_m_s, 0), frame=0), CommandRequest(43001, (altitude_m,), frame=0))

    def guided_target_requests(self, position_m: tuple[float, float], altitude_m: float) -> tuple[CommandRequest, ...]:
        return (CommandRequest(REPOSITION, position_m),)

    def operator_commands(self) -> list[OperatorCommand]:
        out, self.commands_in = self.commands_in, []
        return out

    def traffic_reports(self) -> list[TrafficReport]:
        out, self.traffic_in = self.traffic_in, []
        return out

    def answer(self, command: OperatorCommand, answer: Answer) -> None:
        self.answers_out.append((command, answer))

    def send_requests(self, requests: tuple[CommandRequest, ...]) -> None:
        if not self.connected:
            raise AutopilotError(ErrorKind.NO_LINK, "no connection")
        if requests[0].command == REPOSITION:
            self.repositions.append(requests[0].params)
            self.target_point_m = requests[0].params
            return
        self.sent.append(requests)

    def outcome(self, requests: tuple[CommandRequest, ...]) -> tuple[bool, list[str]]:
        return self.outcomes.get(requests, (False, []))

    def forget(self, requests: tuple[CommandRequest, ...]) -> None:
        self.forgotten.append(requests)

    def send_setpoint(self, setpoint: Setpoint) -> None:
        self.setpoints.append(setpoint)

    def send_heartbeat(self, status: CompanionStatus) -> None:
        self.heartbeats.append(status)

    def send_alert(self, text: str) -> None:
        self.alerts.append(text)

    # what the tests look at
    def sent_count(self, requests) -> int:
        return sum(r == requests for r in self.sent)


class FakePeers:
    """The peer link's side the agent uses: states in (with their receive time), states out."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.inbox: list[tuple[PeerState, float]] = []
        self.late: list[PeerState] = []  # genuine states the verifier refused as out of window
        self.published: list[PeerState] = []
        self.published_wall_s: list[float] = []

    def poll(self, now_s: float | None = None) -> list[tuple[PeerState, float]]:
        out, self.inbox = self.inbox, []
        return out

    def out_of_window(self) -> list[PeerState]:
        out, self.late = self.late, []
        return out

    def events(self) -> list[tuple[str, int]]:
        return []

    def publish(self, state: PeerState) -> None:
        self.published.append(state)
        self.published_wall_s.append(self.clock())

    def stats(self) -> dict:
        return {"published": len(self.published)}


class Flight:
    """Vehicle 1 of sitl_headon.toml (or of ``scenario``) flying east at its speed; one sample per ``tick``."""

    def __init__(self, scenario=SCENARIO, **agent: object) -> None:
        self.clock = FakeClock()
        settings = AgentSettings.from_dict({**scenario.sections["agent"], **agent})
        self.autopilot = FakeAutopilot(self.clock, settings.heartbeat_timeout_s)
        self.peers = FakePeers(self.clock)
        self.agent = Agent(scenario, 1, settings, self.autopilot, self.peers, wall_clock=self.clock)
        self.t_s = T0_S
        self.east_m = -1500.0
        self.guided = True
        self.wind_en_m_s = (0.0, 0.0)  # what the autopilot reports

    @property
    def speed_altitude(self):
        return self.autopilot.speed_and_altitude_requests(SPEED_M_S, self.agent.settings.altitude_m)

    @property
    def streams(self):
        return self.autopilot.stream_requests()

    def sample(self, gap_s: float = DT_S) -> Telemetry:
        self.t_s += gap_s
        self.east_m += SPEED_M_S * gap_s
        return Telemetry(self.t_s, (self.east_m, 0.0), 0.0, 0.0, SPEED_M_S,
                         "GUIDED" if self.guided else "LOITER", self.guided, self.wind_en_m_s)

    def tick(self, n: int = 1, gap_s: float = DT_S, wall_s: float | None = None) -> None:
        """``n`` loop turns, each with one sample ``gap_s`` of swarm time later."""
        for _ in range(n):
            self.clock.now_s += gap_s if wall_s is None else wall_s
            self.autopilot.samples = [self.sample(gap_s)]
            self.autopilot.guided_target = GuidedTarget(self.t_s, self.autopilot.target_point_m)
            self.agent.run_once(timeout_s=0.0)

    def silence(self, wall_s: float, step_s: float = DT_S) -> None:
        """Loop turns without telemetry for ``wall_s`` of wall time."""
        for _ in range(round(wall_s / step_s)):
            self.clock.now_s += step_s
            self.agent.run_once(timeout_s=0.0)

    def peer(self, aux_m: tuple[float, float], position_m: tuple[float, float] = (1500.0, 0.0), vid: int = 2,
             seq: int = 1) -> None:
        self.peers.inbox.append((PeerState(vid, seq, self.t_s, position_m, aux_m, math.pi, SPEED_M_S), 0.0))

    def published_since(self, count: int) -> tuple[list[PeerState], list[float]]:
        """The states published after the first ``count``, and the wall time between them."""
        walls = self.peers.published_wall_s[count:]
        return self.peers.published[count:], [b - a for a, b in zip(walls, walls[1:])]

    def assert_at_the_publish_rate(self, gaps: list[float]) -> None:
        """Each publication one publish period after the last, give or take a loop turn."""
        period = 1.0 / self.agent.settings.publish_rate_hz
        assert gaps and all(period - 1e-9 <= g <= period + DT_S + 1e-9 for g in gaps), gaps

    def lose_link(self) -> None:
        """No heartbeat from the autopilot (nor anything else) for the heartbeat timeout."""
        self.autopilot.heard = False
        self.silence(self.agent.settings.heartbeat_timeout_s + DT_S)

    def heartbeat_back(self) -> None:
        self.autopilot.heard = True
        self.silence(DT_S)

    def operator(self, intent: Intent) -> None:
        """A ground station's command to the agent, read at the next loop turn."""
        self.autopilot.commands_in.append(OperatorCommand(intent, 221, 255, 190))

    def tick_without_report(self, n: int) -> None:
        """Loop turns with a sample each but no new report of the GUIDED target."""
        for _ in range(n):
            self.clock.now_s += DT_S
            self.autopilot.samples = [self.sample()]
            self.agent.run_once(timeout_s=0.0)

    def engaged(self) -> "Flight":
        self.tick()
        assert self.agent.phase is Phase.ENGAGED
        return self


# --- the fakes are the interface ----------------------------------------------------------------


def _members(protocol) -> set[str]:
    return {n for n in dir(protocol) if not n.startswith("_")} | set(typing.get_type_hints(protocol))


def test_the_fake_autopilot_and_arduplane_provide_every_member_of_the_autopilot_interface():
    from swarm_agent.autopilots.arduplane import ArduPlane

    wanted = _members(Autopilot)
    from swarm_agent.core.frames import GeoOrigin
    from swarm_agent.transport.mavlink_link import AutopilotSettings

    arduplane = ArduPlane(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), GeoOrigin(47.0, 8.0))
    assert wanted <= set(dir(FakeAutopilot(FakeClock(), 3.0))) and wanted <= set(dir(arduplane))


def test_the_real_peer_link_provides_every_method_of_the_fake():
    from swarm_agent.transport.peers import PeerLink

    assert {n for n in dir(FakePeers) if not n.startswith("_")} <= set(dir(PeerLink))


def test_the_agent_imports_no_pymavlink():
    code = "import sys, swarm_agent.agent; sys.exit('pymavlink' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# --- start-up -----------------------------------------------------------------------------------


def test_start_up_switches_to_guided_and_holds_speed_and_altitude():
    f = Flight()
    f.agent.start()
    assert f.autopilot.asked == ["heartbeat", "streams", "envelope", "setpoint_loss", "guided", "speed_altitude"]


def test_an_autopilot_mission_is_downloaded_after_the_streams_and_before_anything_is_checked_or_engaged(tmp_path):
    from swarm_agent.core.frames import enu_to_geodetic
    from swarm_agent.core.missions import MissionItem

    path = tmp_path / "autopilot.toml"
    path.write_text(f'[scenario]\nextends = "{CONFIG / "sitl_headon.toml"}"\n\n[[vehicles]]\nid = 1\ntype = "uav"\n'
                    'initial_heading_rad = 0.0\ninitial_position_m = [-1500.0, 0.0]\n'
                    'trajectory = { mission = "autopilot", speed_m_s = 6.0 }\n')
    f = Flight(load_scenario(path))
    f.autopilot.mission_items = [
        MissionItem(k + 1, 3, 16, (0.0,) * 4, *enu_to_geodetic(east, 0.0, 0.0, SCENARIO.origin)[:2], 100.0, "item")
        for k, east in enumerate((-1500.0, 1500.0))]
    f.agent.start()
    assert f.autopilot.asked == ["heartbeat", "streams", "mission", "envelope", "setpoint_loss", "guided",
                                 "speed_altitude"]
    assert f.agent.tracks.evaluate(100.0)[0][0] == pytest.approx((-900.0, 0.0), abs=0.01)


def _refused_at_start_up(f: "Flight") -> ConfigError:
    with pytest.raises(ConfigError) as info:
        f.agent.start()
    assert "guided" not in f.autopilot.asked  # nothing is asked of the aircraft after the refusal
    return info.value


def test_start_up_refuses_a_bank_limit_beyond_the_autopilots_naming_its_parameter():
    f = Flight()
    f.autopilot.limits = dataclasses.replace(f.autopilot.limits, bank_limit_deg=40.0)
    error = _refused_at_start_up(f)
    assert [v.rule for v in error.violations] == ["autopilot_bank_limit"] and "ROLL_LIMIT_DEG = 40" in str(error)


def test_start_up_refuses_an_airspeed_outside_the_autopilots_range_naming_its_parameters():
    f = Flight()
    f.autopilot.limits = dataclasses.replace(f.autopilot.limits, airspeed_min_m_s=14.0, airspeed_max_m_s=30.0)
    error = _refused_at_start_up(f)
    assert [v.rule for v in error.violations] == ["autopilot_airspeed"]
    assert "AIRSPEED_MIN = 14" in str(error) and "AIRSPEED_MAX = 30" in str(error)


def test_start_up_refuses_a_turn_rate_that_stall_prevention_would_not_leave():
    f = Flight()  # 12 m/s at 45 degrees: stall prevention leaves 45 degrees from V_min = 12 cos(45)^0.5
    f.autopilot.limits = dataclasses.replace(f.autopilot.limits, airspeed_min_m_s=11.0)
    error = _refused_at_start_up(f)
    assert [v.rule for v in error.violations] == ["autopilot_turn_rate"] and "STALL_PREVENTION" in str(error)
    f = Flight()
    f.autopilot.limits = dataclasses.replace(f.autopilot.limits, airspeed_min_m_s=11.0, stall_prevention=False)
    f.agent.start()  # without stall prevention the roll limit alone counts


def test_start_up_left_to_wait_selects_no_mode_and_asks_no_speed():
    f = Flight(engage="wait")
    f.agent.start()
    assert f.autopilot.asked == ["heartbeat", "streams", "envelope", "setpoint_loss"]


def test_start_up_arms_only_a_disarmed_aircraft_when_told_to():
    f = Flight(arm=True)
    f.autopilot.armed = False
    f.agent.start()
    assert f.autopilot.asked == ["heartbeat", "streams", "envelope", "setpoint_loss", "guided", "arm", "speed_altitude"]
    g = Flight(arm=True)
    g.agent.start()
    assert "arm" not in g.autopilot.asked


def test_start_up_warns_when_a_silent_aircraft_could_stray_beyond_the_ghost_margin(caplog):
    f = Flight()
    f.autopilot.loss = SetpointLoss(lapse_s=3.0, loiter_radius_m=400.0)  # 12 x 3 + 400 > 345.6 m
    f.agent.start()
    assert f.agent.counters["ghost_margin_short"] == 1
    assert "[ghost_margin] vehicle 1: once silent it may stray" in caplog.text
    assert f.agent.phase is Phase.WAITING  # a warning: the agent still starts


def test_the_loiter_is_never_tighter_than_the_bank_limit_allows(caplog):
    f = Flight()  # 12 m/s at 45 deg: a 14.68 m turn radius
    f.autopilot.loss = SetpointLoss(lapse_s=30.0, loiter_radius_m=0.0)
    f.agent.start()
    assert "12 m/s x (30 + 1) s + max(14.68, 2 x 14.68) m = 401.4 m" in caplog.text


def test_start_up_warns_of_a_gcs_failsafe_that_would_fly_the_aircraft_away_from_its_loiter_point(caplog):
    f = Flight()
    f.autopilot.loss = SetpointLoss(3.0, 60.0, elsewhere="FS_GCS_ENABL = 1 with FS_LONG_ACTN = 1: ...")
    f.agent.start()
    assert f.agent.counters["gcs_failsafe_action"] == 1
    assert "[gcs_failsafe_action] vehicle 1: FS_GCS_ENABL = 1 with FS_LONG_ACTN = 1" in caplog.text
    assert f.agent.phase is Phase.WAITING  # a warning: the agent still starts


def test_start_up_within_the_ghost_margin_warns_of_nothing():
    f = Flight()
    f.agent.start()
    assert "ghost_margin_short" not in f.agent.counters


@pytest.mark.parametrize("step", ["streams", "guided", "speed_altitude"])
def test_a_refusal_at_start_up_raises_the_typed_error(step):
    f = Flight()
    f.autopilot.refuse = {step}
    with pytest.raises(AutopilotError) as raised:
        f.agent.start()
    assert raised.value.kind is ErrorKind.REFUSED and raised.value.command_name == step
    assert f.autopilot.asked[-1] == step


# --- engaging -----------------------------------------------------------------------------------


def test_waiting_engages_on_the_first_sample_in_guided_and_asks_for_speed_and_altitude():
    f = Flight()
    f.guided = False
    f.tick(3)
    assert f.agent.phase is Phase.WAITING and not f.autopilot.setpoints
    f.guided = True
    f.tick()
    assert f.agent.phase is Phase.ENGAGED and len(f.autopilot.setpoints) == 1
    assert f.autopilot.sent == [f.speed_altitude]
    assert f.agent.mission_start_s == f.t_s  # the trajectories' t = 0: the first engaged sample


def test_the_auxiliary_is_placed_ahead_at_r_b_on_engaging():
    f = Flight().engaged()
    assert f.agent.aux[0].tolist() == pytest.approx([f.east_m + R_B_M, 0.0])


def test_engagement_is_blocked_while_the_new_auxiliary_would_be_within_r_alpha_of_a_neighbours():
    f = Flight()
    f.guided = False
    f.tick()
    aux_would_be = f.east_m + SPEED_M_S * DT_S + R_B_M
    f.peer(aux_m=(aux_would_be + 0.9 * R_ALPHA_M, 0.0), position_m=(aux_would_be + 1000.0, 0.0))
    f.guided = True
    f.tick()
    assert f.agent.phase is Phase.WAITING and f.agent.counters["engage_blocked"] == 1
    assert not f.autopilot.setpoints and not f.autopilot.sent
    f.peer(aux_m=(aux_would_be + 1.1 * R_ALPHA_M + 1.0, 0.0), position_m=(aux_would_be + 1000.0, 0.0), seq=2)
    f.tick()
    assert f.agent.phase is Phase.ENGAGED and f.agent.counters["engage_blocked"] == 1


def test_engagement_is_blocked_while_the_new_auxiliary_would_be_within_a_i_of_a_barrier_intruder():
    f = Flight()
    f.guided = False
    f.tick()
    bound = f.agent.stats()["traffic"]["intruder_bound_m_s"]
    inner = float(f.agent._intruder_radii[0][0])
    aux_would_be = f.east_m + SPEED_M_S * DT_S + R_B_M
    altitude = f.agent.scenario.origin.alt_m + f.agent.settings.altitude_m
    f.autopilot.traffic_in = [TrafficReport(0xA1B2C3, f.t_s, (aux_would_be + 0.9 * inner, 0.0), altitude,
                                            (0.5 * bound, 0.0), 0.0, 1)]
    f.guided = True
    f.tick()
    assert f.agent.phase is Phase.WAITING and f.agent.counters["engage_blocked_intruder"] == 1
    f.autopilot.traffic_in = [TrafficReport(0xA1B2C3, f.t_s, (aux_would_be + 2.0 * inner, 0.0), altitude,
                                            (0.5 * bound, 0.0), 0.0, 1)]
    f.tick()
    assert f.agent.phase is Phase.ENGAGED and f.agent.counters["engage_blocked_intruder"] == 1


def test_a_neighbour_within_h_alpha_makes_the_agent_avoid_and_flag_it():
    f = Flight()
    f.tick()  # engaged, auxiliary at east + r_B, its target moving east
    assert not f.peers.published[-1].status & PeerStatus.AVOIDING
    ahead = float(f.agent.aux[0][0]) + 0.95 * SCENARIO.geometry.h_alpha_m  # beyond r_alpha, within h_alpha
    f.peer(aux_m=(ahead, 0.0), position_m=(ahead, 0.0))
    f.tick(2)
    assert f.agent.phase is Phase.ENGAGED and f.peers.published[-1].status & PeerStatus.AVOIDING


# --- operator mode ------------------------------------------------------------------------------


def test_leaving_guided_stops_commanding_and_shares_the_vehicle_position_flagged_not_commanding():
    f = Flight().engaged()
    f.tick(5)
    sent = len(f.autopilot.setpoints)
    f.guided = False
    f.tick(5)
    assert f.agent.phase is Phase.NOT_COMMANDING and len(f.autopilot.setpoints) == sent
    last = f.peers.published[-1]
    assert last.status == PeerStatus.NOT_COMMANDING and last.aux_position_m == last.position_m
    assert f.autopilot.forgotten == [f.speed_altitude]  # its answers are not waited for any more


def test_back_in_guided_the_agent_waits_to_be_handed_back():
    f = Flight().engaged()
    f.guided = False
    f.tick()
    f.guided = True  # a pilot's switch, or a fence recovery: not the agent's GUIDED
    f.tick(20)
    assert f.agent.phase is Phase.NOT_COMMANDING and not f.agent.authority
    assert f.peers.published[-1].status == PeerStatus.NOT_COMMANDING


def test_handed_back_in_guided_the_agent_re_engages_and_asks_for_speed_and_altitude_again():
    f = Flight().engaged()
    f.guided = False
    f.tick()
    f.guided = True
    f.tick()
    f.operator(Intent.HAND_BACK)
    f.tick()
    assert f.autopilot.answers_out[-1][1] is Answer.ACCEPTED
    assert f.agent.phase is Phase.ENGAGED and f.agent.counters["phase_engaged"] == 2
    assert f.autopilot.sent == [f.speed_altitude, f.speed_altitude]
    assert f.agent.aux[0].tolist() == pytest.approx([f.east_m + R_B_M, 0.0])  # placed anew


def test_a_hand_back_outside_guided_is_rejected_and_changes_nothing():
    f = Flight().engaged()
    f.guided = False
    f.tick()
    f.operator(Intent.HAND_BACK)
    f.tick()
    assert f.autopilot.answers_out[-1][1] is Answer.REJECTED and not f.agent.authority
    f.guided = True
    f.tick(5)
    assert f.agent.phase is Phase.NOT_COMMANDING


def test_taken_over_by_a_ground_station_the_agent_stops_commanding_at_once():
    f = Flight().engaged()
    f.tick(5)
    sent = len(f.autopilot.setpoints)
    f.operator(Intent.TAKE_OVER)
    f.tick(5)
    assert f.autopilot.answers_out[-1][1] is Answer.ACCEPTED
    assert f.agent.phase is Phase.NOT_COMMANDING and len(f.autopilot.setpoints) == sent


def test_any_other_command_to_the_agent_is_answered_unsupported():
    f = Flight().engaged()
    f.operator(Intent.UNSUPPORTED)
    f.tick()
    assert f.autopilot.answers_out[-1][1] is Answer.UNSUPPORTED and f.agent.phase is Phase.ENGAGED


# --- the end state kept ready: the GUIDED target point under the aircraft ----------------------


def test_while_engaged_the_guided_target_moves_to_the_aircraft_once_a_reposition_period():
    f = Flight().engaged()
    first = f.east_m
    f.tick(round(2.0 / DT_S))
    assert len(f.autopilot.repositions) == 3  # at 0, 1 and 2 s
    assert [e for e, _ in f.autopilot.repositions] == pytest.approx([first, first + 12.0, first + 24.0], abs=0.7)


def test_the_shared_state_carries_the_loiter_point_the_autopilot_reported_and_its_ghost_radius():
    f = Flight()
    f.agent.start()
    f.engaged()
    assert f.peers.published[-1].loiter_point_m is None  # not yet reported by the autopilot
    f.tick()
    shared = f.peers.published[-1]
    assert shared.loiter_point_m == f.autopilot.repositions[0]
    # 12 m/s x (3 s lapse + 1 s) + the 60 m loiter (wider than two 14.68 m turns at 45 deg)
    assert shared.ghost_radius_m == pytest.approx(12.0 * 4.0 + 60.0)


def test_in_wind_the_ghost_radius_is_taken_at_the_ground_speed_with_the_wind_behind():
    f = Flight()
    f.agent.start()
    f.wind_en_m_s = (0.0, 3.0)
    f.engaged()
    f.tick()
    # (12 + 3) m/s x (3 s lapse + 1 s) + the 60 m loiter (wider than two 22.9 m turns at 15 m/s)
    assert f.peers.published[-1].ghost_radius_m == pytest.approx(15.0 * 4.0 + 60.0)


def test_the_ghost_radius_follows_the_wind_as_it_changes_in_flight():
    f = Flight()
    f.agent.start()
    f.engaged()
    f.tick()
    assert f.peers.published[-1].ghost_radius_m == pytest.approx(12.0 * 4.0 + 60.0)
    f.wind_en_m_s = (0.0, 3.0)
    f.tick()
    assert f.peers.published[-1].ghost_radius_m == pytest.approx(15.0 * 4.0 + 60.0)
    f.wind_en_m_s = (0.0, 0.0)
    f.tick()
    assert f.peers.published[-1].ghost_radius_m == pytest.approx(12.0 * 4.0 + 60.0)


def test_a_reported_wind_the_parameters_do_not_tolerate_is_warned_of_once_per_rule(caplog):
    f = Flight()
    f.agent.start()
    tolerated = f.agent.wind.tolerated["wind_speed_budget"]
    f.wind_en_m_s = (tolerated + 0.3, 0.0)
    f.engaged()
    f.tick(20)
    assert f.agent.counters["wind_beyond_margin"] >= 1
    assert "wind_speed_budget" in caplog.text
    warned = f.agent.counters["wind_beyond_margin"]
    f.wind_en_m_s = (tolerated - 0.2, 0.0)  # wavering on the edge: not warned of again
    f.tick(5)
    f.wind_en_m_s = (tolerated + 0.3, 0.0)
    f.tick(5)
    assert f.agent.counters["wind_beyond_margin"] == warned


def test_a_guided_target_moved_by_someone_else_is_a_handoff():
    f = Flight().engaged()
    f.tick(round(1.5 / DT_S))
    sent, moved = len(f.autopilot.setpoints), len(f.autopilot.repositions)
    f.autopilot.target_point_m = (5000.0, 5000.0)  # a ground station's go-to
    f.tick(round(3.0 / DT_S))
    assert f.agent.phase is Phase.NOT_COMMANDING and f.agent.counters["handoffs"] == 1
    assert len(f.autopilot.setpoints) == sent and len(f.autopilot.repositions) == moved  # nothing overwritten
    assert f.peers.published[-1].status == PeerStatus.NOT_COMMANDING


def test_the_guided_target_is_moved_only_right_after_a_fresh_report_of_it():
    f = Flight().engaged()
    moved = len(f.autopilot.repositions)
    f.autopilot.samples = [f.sample()]
    f.autopilot.guided_target = GuidedTarget(f.t_s - 1.0, f.autopilot.target_point_m)  # a second old
    f.tick_without_report(round(2.0 / DT_S))
    assert len(f.autopilot.repositions) == moved


def test_after_stale_telemetry_in_guided_the_agent_resumes_only_if_the_target_is_still_its_own():
    f = Flight().engaged()
    f.tick(round(1.5 / DT_S))
    f.silence(0.6)
    assert f.agent.phase is Phase.TELEMETRY_STALE
    f.autopilot.target_point_m = (5000.0, 5000.0)  # moved meanwhile
    f.tick()
    assert f.agent.phase is Phase.NOT_COMMANDING and f.agent.counters["handoffs"] == 1


# --- our own clock off --------------------------------------------------------------------------

FAR_PEER_M = (1500.0, 3000.0)  # a peer's auxiliary and position far from vehicle 1's track


def late_peer(f: Flight, vid: int, seq: int) -> None:
    """A genuine state of ``vid`` the verifier refused as beyond our window."""
    f.peers.late.append(PeerState(vid, seq, f.t_s + 5.0, FAR_PEER_M, FAR_PEER_M, math.pi, SPEED_M_S))


def test_when_every_peer_heard_is_beyond_our_window_the_agent_holds_and_says_its_clock_is_off():
    f = Flight().engaged()
    for seq in range(1, round(1.5 / DT_S)):
        f.peer(FAR_PEER_M, FAR_PEER_M, vid=2, seq=seq)
        f.peer(FAR_PEER_M, FAR_PEER_M, vid=3, seq=seq)
        f.tick()
    sent, moved = len(f.autopilot.setpoints), len(f.autopilot.repositions)
    late_peer(f, 2, 100)
    f.tick()
    assert f.agent.phase is Phase.ENGAGED  # vehicle 3's latest state was in our window
    late_peer(f, 3, 100)
    f.tick()
    assert f.agent.phase is Phase.CLOCK_FAULT and f.agent.counters["phase_clock_fault"] == 1
    assert f.autopilot.alerts == ["swarm: clock off, peers refused; loitering"]
    for seq in range(101, 101 + round(2.0 / DT_S)):
        late_peer(f, 2, seq)
        late_peer(f, 3, seq)
        f.tick()
    assert f.agent.phase is Phase.CLOCK_FAULT
    assert len(f.autopilot.setpoints) == sent + 1  # none since: the setpoints lapse, the aircraft loiters
    assert len(f.autopilot.repositions) == moved  # at the point the peers hold its ghost at
    shared = f.peers.published[-1]
    assert shared.status & PeerStatus.CLOCK_FAULT and shared.loiter_point_m == f.autopilot.repositions[-1]


def test_one_peer_beyond_our_window_among_peers_within_it_is_its_clock_fault_not_ours():
    f = Flight().engaged()
    for seq in range(1, 30):
        f.peer(FAR_PEER_M, FAR_PEER_M, vid=2, seq=seq)
        late_peer(f, 3, seq)
        f.tick()
    assert f.agent.phase is Phase.ENGAGED and "phase_clock_fault" not in f.agent.counters


def test_a_peer_last_heard_longer_ago_than_the_stale_time_does_not_vouch_for_our_clock():
    f = Flight().engaged()
    f.peer(FAR_PEER_M, FAR_PEER_M, vid=3, seq=1)
    f.tick()
    f.tick(round(f.agent.settings.peer_stale_after_s / DT_S) + 1)
    late_peer(f, 2, 1)
    f.tick()
    assert f.agent.phase is Phase.CLOCK_FAULT


def test_after_a_clock_fault_the_agent_commands_again_once_a_peer_state_is_in_its_window():
    f = Flight().engaged()
    late_peer(f, 2, 1)
    f.tick()
    assert f.agent.phase is Phase.CLOCK_FAULT
    f.tick(round(1.0 / DT_S))
    sent = len(f.autopilot.setpoints)
    f.peer(FAR_PEER_M, FAR_PEER_M, vid=2, seq=2)
    f.tick()
    assert f.agent.phase is Phase.ENGAGED and len(f.autopilot.setpoints) == sent + 1
    assert not f.peers.published[-1].status & PeerStatus.CLOCK_FAULT


def test_out_of_guided_during_a_clock_fault_is_an_operator_handoff():
    f = Flight().engaged()
    late_peer(f, 2, 1)
    f.tick()
    f.guided = False
    f.tick()
    assert f.agent.phase is Phase.NOT_COMMANDING and f.agent.counters["handoffs"] == 1


# --- positions skipped --------------------------------------------------------------------------


def _two_samples_read_after(flight: "Flight", wall_s: float) -> None:
    """A read that finds two positions, ``wall_s`` after the read before it left the link empty."""
    flight.clock.now_s += wall_s
    flight.autopilot.samples = [flight.sample(), flight.sample()]
    flight.agent.run_once(timeout_s=0.0)


def test_positions_that_waited_while_the_agent_was_away_a_period_are_skipped_by_the_agent():
    flight = Flight().engaged()
    _two_samples_read_after(flight, 2 * DT_S)
    assert flight.agent.counters["samples_skipped"] == 1 and flight.agent.counters["samples_arrived_together"] == 0


def test_positions_that_came_together_within_a_period_of_an_empty_read_are_counted_as_sent_bunched():
    flight = Flight().engaged()
    _two_samples_read_after(flight, 0.5 * DT_S)
    assert flight.agent.counters["samples_skipped"] == 1 and flight.agent.counters["samples_arrived_together"] == 1


def test_positions_skipped_while_commanding_are_counted_apart_from_those_skipped_before():
    flight = Flight()
    flight.agent.start()
    _two_samples_read_after(flight, 2 * DT_S)  # read before it engaged: a backlog, no control period lost
    assert flight.agent.counters["samples_skipped"] == 1
    assert flight.agent.counters["samples_skipped_commanding"] == 0
    flight.engaged()
    _two_samples_read_after(flight, 2 * DT_S)
    assert flight.agent.counters["samples_skipped"] == 2
    assert flight.agent.counters["samples_skipped_commanding"] == 1


# --- stale telemetry ----------------------------------------------------------------------------


def test_no_position_for_the_telemetry_timeout_is_telemetry_stale():
    f = Flight().engaged()
    timeout = f.agent.settings.telemetry_timeout_s
    f.silence(timeout - DT_S)
    assert f.agent.phase is Phase.ENGAGED
    f.silence(2 * DT_S)
    assert f.agent.phase is Phase.TELEMETRY_STALE


def test_while_telemetry_is_stale_the_last_state_is_published_at_the_publish_rate_flagged():
    f = Flight().engaged()
    f.silence(0.6)
    assert f.agent.phase is Phase.TELEMETRY_STALE
    before, sent = len(f.peers.published), len(f.autopilot.setpoints)
    f.silence(1.0)
    stale, gaps = f.published_since(before)
    f.assert_at_the_publish_rate(gaps)
    assert {s.status for s in stale} == {PeerStatus.TELEMETRY_STALE} and {s.time_s for s in stale} == {f.t_s}
    assert len(f.autopilot.setpoints) == sent


def test_telemetry_back_within_r_b_resumes_with_the_same_auxiliary():
    f = Flight().engaged()
    aux = f.agent.aux.copy()
    f.silence(0.6)
    f.tick(gap_s=0.6, wall_s=DT_S)  # the aircraft flew on 7 m, well within r_B of its auxiliary
    assert f.agent.phase is Phase.ENGAGED and f.agent.counters["phase_engaged"] == 2
    assert f.agent.aux.tolist() == aux.tolist()


def test_telemetry_back_beyond_r_b_engages_with_a_new_auxiliary():
    f = Flight().engaged()
    f.silence(0.6)
    f.tick(gap_s=60.0, wall_s=DT_S)  # 720 m further east: beyond r_B of the old auxiliary
    assert f.agent.phase is Phase.ENGAGED
    assert f.agent.aux[0].tolist() == pytest.approx([f.east_m + R_B_M, 0.0])


def test_telemetry_back_out_of_guided_is_operator_mode_not_stale():
    f = Flight().engaged()
    f.silence(0.6)
    f.guided = False
    f.tick()
    assert f.agent.phase is Phase.NOT_COMMANDING and f.agent.aux is None


# --- lost link ----------------------------------------------------------------------------------


def test_no_heartbeat_for_the_heartbeat_timeout_is_link_lost():
    f = Flight().engaged()
    f.autopilot.heard = False
    timeout = f.agent.settings.heartbeat_timeout_s
    f.silence(timeout - 2 * DT_S)
    assert f.agent.phase is Phase.TELEMETRY_STALE  # no positions either, meanwhile
    f.silence(3 * DT_S)
    assert f.agent.phase is Phase.LINK_LOST


def test_a_link_lost_to_frames_failing_our_signing_key_says_so(caplog):
    f = Flight().engaged()
    f.autopilot.counters["bad_signature"] = 12  # e.g. the autopilot was given another key in flight
    with caplog.at_level("WARNING", logger="swarm_agent"):
        f.lose_link()
    assert f.agent.phase is Phase.LINK_LOST
    assert "(12 frames so far failed our signing key)" in caplog.text


def test_while_the_link_is_lost_the_last_state_stays_on_the_air_at_the_publish_rate_flagged():
    f = Flight().engaged()
    f.lose_link()
    assert f.agent.phase is Phase.LINK_LOST
    before = len(f.peers.published)
    f.silence(1.0)
    lost, gaps = f.published_since(before)
    f.assert_at_the_publish_rate(gaps)
    assert {s.status for s in lost} == {PeerStatus.AUTOPILOT_LINK_LOST} and {s.time_s for s in lost} == {f.t_s}


def test_before_any_telemetry_a_lost_link_leaves_the_agent_waiting():
    f = Flight()
    f.autopilot.heard = False
    f.silence(f.agent.settings.heartbeat_timeout_s + 1.0)
    assert f.agent.phase is Phase.WAITING and not f.peers.published


def test_heartbeat_back_after_engaging_is_telemetry_stale_until_positions_flow():
    f = Flight().engaged()
    f.lose_link()
    assert f.agent.phase is Phase.LINK_LOST
    f.heartbeat_back()
    assert f.agent.phase is Phase.TELEMETRY_STALE
    f.tick()  # within r_B of its auxiliary still: resumed
    assert f.agent.phase is Phase.ENGAGED and f.agent.counters["phase_engaged"] == 2


def test_heartbeat_back_without_an_auxiliary_is_waiting():
    f = Flight().engaged()
    f.guided = False
    f.tick()
    f.lose_link()
    assert f.agent.phase is Phase.LINK_LOST
    f.heartbeat_back()
    assert f.agent.phase is Phase.WAITING


def test_a_reconnection_asks_for_the_streams_again_once_the_heartbeat_is_back_but_never_the_mode():
    f = Flight()
    f.agent.start()
    f.engaged()
    f.lose_link()
    f.agent.reconnect()
    assert f.autopilot.asked[-2:] == ["close", "open"] and f.agent.counters["reconnects"] == 1
    f.silence(DT_S)
    assert f.streams not in f.autopilot.sent  # no heartbeat yet: nothing to ask
    f.heartbeat_back()
    assert f.autopilot.sent_count(f.streams) == 1
    assert f.autopilot.asked.count("guided") == 1  # the start-up's


# --- requests sent without waiting --------------------------------------------------------------


def test_accepted_requests_are_not_asked_again():
    f = Flight().engaged()
    f.autopilot.outcomes[f.speed_altitude] = ACCEPTED
    f.tick(round(3 * f.autopilot.command_timeout_s / DT_S))
    assert f.autopilot.sent_count(f.speed_altitude) == 1 and f.autopilot.forgotten == [f.speed_altitude]
    assert f.agent.counters["speed_altitude_requests_failed"] == 0


def test_refused_speed_and_altitude_are_counted_and_asked_again():
    f = Flight().engaged()
    f.autopilot.outcomes[f.speed_altitude] = DENIED
    f.tick()
    assert f.autopilot.sent_count(f.speed_altitude) == 2
    assert f.agent.counters["speed_altitude_requests_failed"] == 1


def test_unanswered_speed_and_altitude_are_asked_again_after_the_command_timeout():
    f = Flight().engaged()
    f.tick(round(f.autopilot.command_timeout_s / DT_S) - 2)
    assert f.autopilot.sent_count(f.speed_altitude) == 1
    f.tick(3)
    assert f.autopilot.sent_count(f.speed_altitude) == 2
    assert f.agent.counters["speed_altitude_requests_failed"] == 1


def test_refused_or_unanswered_stream_requests_are_counted_and_asked_again():
    f = Flight().engaged()
    f.agent.reconnect()
    f.silence(DT_S)
    f.autopilot.outcomes[f.streams] = DENIED
    f.silence(DT_S)
    assert f.autopilot.sent_count(f.streams) == 2 and f.agent.counters["stream_requests_failed"] == 1
    del f.autopilot.outcomes[f.streams]
    f.silence(f.autopilot.command_timeout_s + DT_S)
    assert f.autopilot.sent_count(f.streams) == 3 and f.agent.counters["stream_requests_failed"] == 2


def test_requests_that_cannot_be_sent_are_counted_and_sent_at_the_next_check():
    f = Flight()
    f.autopilot.connected = False
    f.tick()
    assert f.agent.counters["speed_altitude_requests_failed"] == 1 and not f.autopilot.sent
    f.autopilot.connected = True
    f.silence(DT_S)
    assert f.autopilot.sent == [f.speed_altitude]


def test_positions_at_under_half_the_control_rate_ask_for_the_streams_again():
    f = Flight().engaged()
    f.tick(15, gap_s=0.2, wall_s=DT_S)  # 5 Hz of the autopilot's clock for 3 s
    assert f.agent.counters["streams_slow"] >= 1
    assert f.autopilot.sent_count(f.streams) == 1


def test_positions_at_the_control_rate_are_not_slow():
    f = Flight().engaged()
    f.tick(100)
    assert f.agent.counters["streams_slow"] == 0 and f.streams not in f.autopilot.sent


# --- peers, ticks, heartbeats -------------------------------------------------------------------


def test_peer_states_before_the_agents_own_first_telemetry_are_counted_and_dropped():
    f = Flight()
    f.peer(aux_m=(0.0, 0.0))
    f.peer(aux_m=(0.0, 0.0), vid=3)
    f.tick()  # peers are read before the sample is: no time of our own yet to judge their age by
    assert f.agent.counters["peer_states_before_own_time"] == 2 and f.agent.table.known_ids() == []
    f.peer(aux_m=(0.0, 0.0), seq=2)
    f.tick()
    assert f.agent.table.known_ids() == [2]


def test_a_sample_too_far_from_the_last_is_an_outage_not_integrated_and_resumed_within_r_b():
    f = Flight().engaged()
    f.tick()
    aux = f.agent.aux.tolist()
    f.tick(gap_s=1.0, wall_s=DT_S)  # 1 s of autopilot time between two ticks: the agent was away
    assert f.agent.counters["telemetry_gaps"] == 1 and f.agent.counters["phase_telemetry_stale"] == 1
    assert f.agent.phase is Phase.ENGAGED and f.agent.aux.tolist() == aux  # 12 m from r_B: resumed, same auxiliary
    f.tick()
    assert f.agent.counters["telemetry_gaps"] == 1 and f.agent.aux.tolist() != aux


def test_every_setpoint_carries_what_the_link_sends():
    f = Flight().engaged()
    f.clock.now_s = 1000.25  # the agent started at 1000 s
    f.tick(wall_s=0.25)
    s = f.autopilot.setpoints[-1]
    assert s.agent_time_ms == 500  # wall ms since the agent started
    assert (s.airspeed_m_s, s.altitude_m) == (SPEED_M_S, f.agent.settings.altitude_m)
    assert s.bank_rad == pytest.approx(math.atan(-s.turn_rate_rad_s * SPEED_M_S / GRAVITY_M_S2))


def test_the_bank_is_for_the_turn_rate_at_the_airframes_turn_efficiency():
    f = Flight(turn_efficiency=0.72, bank_limit_deg=60.0).engaged()
    f.tick()
    s = f.autopilot.setpoints[-1]
    assert s.bank_rad == pytest.approx(math.atan(-s.turn_rate_rad_s * SPEED_M_S / (0.72 * GRAVITY_M_S2)))


def test_turn_rate_tracking_compares_the_measured_turn_with_the_last_command():
    f = Flight().engaged()
    straight = f.sample
    f.sample = lambda gap_s=DT_S: dataclasses.replace(straight(gap_s), turn_rate_rad_s=0.1)  # turning, always
    f.tick(5)
    commanded = [s.turn_rate_rad_s for s in f.autopilot.setpoints[-6:-1]]
    tracking = f.agent.stats()["turn_rate_tracking"]
    assert tracking["ticks"] >= 5
    assert tracking["rms_rad_s"] == pytest.approx(math.sqrt(sum((0.1 - w) ** 2 for w in commanded) / 5), rel=0.2)


@pytest.mark.parametrize("phase, status", [
    (lambda f: f.silence(1.1), CompanionStatus.STANDBY),
    (lambda f: f.tick(22), CompanionStatus.ACTIVE),
    (lambda f: (f.tick(), setattr(f, "guided", False), f.tick(22)), CompanionStatus.STANDBY),
    (lambda f: (f.tick(), f.silence(1.7)), CompanionStatus.CRITICAL),
    (lambda f: (f.tick(), setattr(f.autopilot, "heard", False), f.silence(4.2)), CompanionStatus.CRITICAL),
], ids=["waiting", "engaged", "not_commanding", "telemetry_stale", "link_lost"])
def test_the_companion_heartbeat_says_the_phase(phase, status):
    """Each case stays over a wall second in its phase, so a heartbeat went in it."""
    f = Flight()
    phase(f)
    assert f.autopilot.heartbeats[-1] is status


def test_the_companion_heartbeat_goes_once_a_wall_second():
    f = Flight()
    f.silence(2.5)  # at 0, 1 and 2 s of the agent's clock
    assert len(f.autopilot.heartbeats) == 3


def _with_margins(scenario, **margins):
    return dataclasses.replace(scenario, sections={**scenario.sections, "margins": {"apply": True, **margins}})


def _wide_and_its_margins():
    """sitl_headon at the longer range the margins need (docs/controller.md section 10), its agent
    settings, and the margins an agent of it flies with."""
    wide = load_scenario(CONFIG / "sitl_headon.toml", ["swarm.comm_range_m=4000.0", "swarm.R_alpha_m=3300.0",
                                                       "swarm.h_alpha_m=2000.0"])
    settings = AgentSettings.from_dict(wide.sections["agent"])
    return wide, settings, margins(wide.geometry, wide.gains(), Conditions(
        1 / settings.control_rate_hz, settings.turn_response_s, 0.0, settings.peer_stale_after_s))


def test_with_margins_applied_the_agent_flies_the_radii_inflated_for_its_period_turn_and_peer_age():
    wide, settings, expected = _wide_and_its_margins()
    geometry = control_geometry(_with_margins(wide), settings)
    assert geometry == expected.geometry and geometry.r_alpha_m > wide.geometry.r_alpha_m
    assert control_geometry(wide, settings) == wide.geometry


def test_margins_that_leave_no_band_stop_the_agent_before_it_flies():
    settings = AgentSettings.from_dict({**SCENARIO.sections["agent"], "peer_stale_after_s": 500.0})
    with pytest.raises(ConfigError, match="margin_room"):
        control_geometry(_with_margins(SCENARIO), settings)


def test_under_the_standoff_law_the_agent_flies_its_guidance_angle():
    f = Flight(dataclasses.replace(SCENARIO, heading_law="standoff")).engaged()
    f.tick(100)  # 5 s: the aircraft, faster than its auxiliary, is inside r_phi of it
    position, aux, r_phi = np.array([[f.east_m, 0.0]]), f.agent.aux, f.agent.gains.r_phi_m
    assert float(np.hypot(*(aux[0] - position[0]))) < float(r_phi[0])
    standoff = aux_heading(position, aux, r_phi, "standoff")
    assert f.agent.last_output.heading.aux_heading_rad == pytest.approx(standoff)
    assert abs(float(standoff[0] - aux_heading(position, aux, r_phi, "eq15")[0])) > 1e-3


def _traffic(address: int, east_m: float, time_s: float, altitude_m: float = 684.0) -> TrafficReport:
    return TrafficReport(address, time_s, (east_m, 0.0), altitude_m, (-20.0, 0.0), 0.0, 1)


def test_adsb_traffic_is_kept_beside_the_peers_and_what_is_not_traffic_is_counted_by_reason():
    # vehicle 2 of sitl_headon.toml with an ADS-B out of its own
    scenario = load_scenario(CONFIG / "sitl_headon.toml", ["vehicles.2.icao_address=0xC0FFEE"])
    f = Flight(scenario).engaged()
    t0, altitude = f.t_s, scenario.origin.alt_m + f.agent.settings.altitude_m
    ahead = f.east_m + 800.0
    f.autopilot.traffic_in = [_traffic(0xA1B2C3, ahead, t0, altitude),
                              _traffic(0xC0FFEE, 1500.0, t0, altitude),  # vehicle 2: a peer, not traffic
                              _traffic(0xBEEF, ahead, t0, altitude + 500.0)]  # far above the swarm
    f.tick()
    stats = f.agent.stats()["traffic"]
    assert (stats["tracks"], stats["dropped"]) == (1, {"traffic_member": 1, "traffic_altitude": 1})
    assert f.agent.traffic.intruders(t0 + 1.0).position_m.tolist() == [[ahead - 20.0, 0.0]]


def _head_on(f, speed_m_s: float, ahead_m: float = 800.0) -> TrafficReport:
    altitude = f.agent.scenario.origin.alt_m + f.agent.settings.altitude_m
    return TrafficReport(0xA1B2C3, f.t_s, (f.east_m + ahead_m, 0.0), altitude, (-speed_m_s, 0.0), 0.0, 1)


def test_traffic_faster_than_the_bound_coming_head_on_is_sidestepped_and_alerted_once():
    f = Flight(SCENARIO).engaged()
    bound = f.agent.stats()["traffic"]["intruder_bound_m_s"]
    f.autopilot.traffic_in = [_head_on(f, 20.0)]
    f.tick()
    assert 20.0 > bound
    assert bool(f.agent.last_output.sidestep.active[0]) and bool(f.agent.last_output.avoiding[0])
    assert f.agent.status() & PeerStatus.INTRUDER_ALERT
    assert [(a.icao_address, a.reason) for a in f.agent.alerts] == [(0xA1B2C3, "beyond_bound")]
    f.tick(5)
    assert len(f.autopilot.alerts) == 1 and f.autopilot.alerts[0].startswith("ADSB A1B2C3 too fast")
    assert f.agent.stats()["traffic"]["alerts"]["beyond_bound"] == 1


def test_traffic_within_the_bound_is_a_barrier_and_raises_no_alert():
    f = Flight(SCENARIO).engaged()
    bound = f.agent.stats()["traffic"]["intruder_bound_m_s"]
    beyond_a_i = float(f.agent.aux[0, 0]) - f.east_m + float(f.agent._intruder_radii[0][0]) + 5.0  # of our auxiliary
    f.autopilot.traffic_in = [_head_on(f, 0.5 * bound, ahead_m=beyond_a_i)]
    f.tick()
    out = f.agent.last_output
    assert not bool(out.sidestep.active[0]) and f.agent.alerts == [] and not f.autopilot.alerts
    alone = Flight(SCENARIO).engaged()
    alone.tick()
    # in its band, east of us: the barrier holds our auxiliary back from it
    assert out.aux_velocity[0, 0] < alone.agent.last_output.aux_velocity[0, 0] - 0.01
    assert not f.agent.status() & PeerStatus.INTRUDER_ALERT


def test_an_intruder_alert_that_flickers_reaches_the_ground_station_once():
    from swarm_agent.agent import ALERT_CLEAR_S
    from swarm_agent.core.intruders import IntruderAlert

    f = Flight(SCENARIO).engaged()
    alert = IntruderAlert(0xA1B2C3, "inside_barrier", 370.0, math.inf, 370.0)
    for t, standing in ((0.0, [alert]), (0.5, []), (1.0, [alert]), (1.0 + ALERT_CLEAR_S + 0.1, []),
                        (1.0 + 2 * ALERT_CLEAR_S, [alert])):
        f.agent._raise_alerts(t, standing)
    assert len(f.autopilot.alerts) == 2 and f.agent.counters["intruder_alert_inside_barrier"] == 2


def test_with_margins_applied_the_intruder_radii_take_r_b_prime():
    wide, _, found = _wide_and_its_margins()
    plain, inflated = Flight(wide).agent, Flight(_with_margins(wide)).agent
    assert inflated._intruder_radii[0][0] - plain._intruder_radii[0][0] == pytest.approx(
        found.r_b_m[0] - wide.vehicle(1).params.r_b_m)
