"""The agent against a real SITL subprocess: engaging, tracking, setpoint modes, start-up checks, frames,
signing.

Trajectory time is simulated time (the SITL's ``--start-epoch`` is the agent's mission start),
so every assertion is on simulated time or on state, never on wall-clock speed.
"""

from __future__ import annotations

import math
import subprocess
import time

import numpy as np
import pytest

from swarm_agent.messages import PeerStatus, Setpoint
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.signing_key import write_key_file
from tests.swarm_agent.agent.conftest import PYTHON, R_B_M, REPO, VEHICLE_1, write_scenario
from swarm_agent.autopilots import arduplane
from tests.sim_bridge.sitl.sitl_harness import mavlink

GUIDED = arduplane.GUIDED


def tracking_errors(f, t_from: float):
    """(sim time, |truth position - desired point|) for every truth sample at or after t_from."""
    tracks = f.agent.tracks
    out = []
    for s in f.observer.truth().get(f.vehicle_id, []):
        if s.sim_time_s >= t_from:
            desired, _ = tracks.evaluate(s.sim_time_s)
            out.append((s.sim_time_s, math.hypot(s.east_m - desired[0, 0], s.north_m - desired[0, 1])))
    return out


@pytest.mark.slow
def test_agent_switches_to_guided_and_streams_setpoints(flight):
    f = flight(speedup=2.0)
    gcs = f.gcs()
    hb = gcs.wait_mode("GUIDED", sim_timeout_s=10)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    f.wait_phase("ENGAGED")

    t0, n0 = f.sim_s(), f.setpoints()
    f.sleep_sim(10.0)
    t1, n1 = f.sim_s(), f.setpoints()
    # one bank setpoint per telemetry sample flown: the control rate (20 Hz) less the samples a
    # loaded machine makes the loop skip; a quarter of it is plenty for the 10 s GUIDED timeout
    assert (n1 - n0) / (t1 - t0) >= 5.0, f.describe()
    # the SITL's 3 s GUIDED timeout never fired: setpoints kept arriving, the truth stayed GUIDED
    assert all(s.mode == GUIDED for s in f.observer.truth()[1] if s.sim_time_s > t0)
    gcs.drain()
    assert gcs.wait(lambda m: m.get_type() == "HEARTBEAT", sim_timeout_s=3).custom_mode == GUIDED
    assert not any("setpoints lost" in t for t in gcs.statustexts)
    # engaged on a sample right after the accepted DO_SET_MODE, not a (1 Hz) heartbeat later:
    # judged on the samples' own times. (How far the SITL's loiter-on-entry bank grows before
    # the first setpoint reaches it is the machine's speed: 3-4 degrees with both cores busy.)
    truth = f.observer.truth()[1]
    t_guided = next(s.sim_time_s for s in truth if s.mode == GUIDED)
    first = next(s for s in f.states() if not s.status & PeerStatus.NOT_COMMANDING)
    assert first.time_s - f.epoch < t_guided + 0.5, (first, t_guided)
    # the shared state says: commanding, auxiliary (not the vehicle) as the shared position
    last = f.states()[-1]
    assert not last.status & (PeerStatus.NOT_COMMANDING | PeerStatus.TELEMETRY_STALE | PeerStatus.AUTOPILOT_LINK_LOST)
    assert math.dist(last.aux_position_m, last.position_m) > 1.0



@pytest.mark.slow
def test_an_agent_signing_with_its_aircrafts_key_flies_while_unsigned_commands_are_dropped(flight, tmp_path):
    key = bytes(range(7, 39))
    write_key_file(tmp_path / "aircraft.key", key)
    f = flight(speedup=5.0, agent={"signing_key_file": str(tmp_path / "aircraft.key")},
               sitl_extra=("--signing-key-hex", key.hex()))
    f.wait_phase("ENGAGED")
    gcs = f.gcs()  # reads the aircraft's signed frames, cannot sign its own
    n0 = f.setpoints()
    gcs.mav.command_long_send(gcs.sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              arduplane.MODE_NUMBERS["MANUAL"], 0, 0, 0, 0, 0)
    gcs.sleep_sim(2.0)
    assert gcs.recv_type("HEARTBEAT").custom_mode == GUIDED  # the unsigned mode change was dropped
    assert f.setpoints() > n0 and f.agent.phase.name == "ENGAGED"
    assert f.inspect(lambda a: a.autopilot.counters["bad_signature"]) == 0

@pytest.mark.slow
def test_single_aircraft_follows_its_straight_track(flight):
    """Batch reference (swarm-sim batch, same scenario): error last exceeds r_B at t = 80 s."""
    f = flight(speedup=10.0)
    f.wait_sim(160.0)
    errors = tracking_errors(f, 100.0)
    assert errors and errors[-1][0] >= 159.0
    worst_t, worst = max(errors, key=lambda e: e[1])
    assert worst < R_B_M, f"tracking error {worst:.1f} m at t = {worst_t:.1f} s"
    # the aircraft stays within r_B of its auxiliary all along (what it shares, sample by sample)
    shared = [s for s in f.states() if not s.status & PeerStatus.NOT_COMMANDING]
    assert len(shared) > 1000
    offsets = [math.dist(s.position_m, s.aux_position_m) for s in shared]
    assert max(offsets) <= R_B_M + 1.0
    # the controller really turned the aircraft, within the bank limit
    banks = [abs(s.bank_rad) for s in f.observer.truth()[1]]
    assert max(banks) > math.radians(10) and max(banks) <= math.radians(45) + 1e-3
    assert f.inspect(lambda a: a.phase.name) == "ENGAGED"


def test_agent_refuses_turn_rate_beyond_bank_limit(tmp_path):
    from swarm_agent.agent import Agent
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import load_scenario

    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    scenario = load_scenario(path)
    with pytest.raises(ConfigError) as exc:
        Agent(scenario, 1, AgentSettings(bank_limit_deg=20.0), autopilot=None, peers=None)
    assert [v.rule for v in exc.value.violations] == ["turn_rate_reachable"]
    assert "omega_bar=0.8172" in str(exc.value)
    # 45 deg at 12 m/s allows g tan(45)/12 = 0.8175 rad/s >= omega-bar: accepted
    Agent(scenario, 1, AgentSettings(bank_limit_deg=45.0), autopilot=None, peers=None)


def test_cli_refuses_turn_rate_beyond_bank_limit_before_connecting(tmp_path):
    """Exit 2 naming the rule, also when no autopilot is listening (nothing is started)."""
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = subprocess.run(
        [PYTHON, "-m", "swarm_agent.cli", "--config", str(path), "--vehicle", "1",
         "--mavlink", "tcp:127.0.0.1:9", "--set", "agent.bank_limit_deg=20"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "turn_rate_reachable" in proc.stderr
    assert "Traceback" not in proc.stderr


NORTHBOUND = {"id": 1, "initial_heading_rad": math.pi / 2,
              "trajectory": {"kind": "line", "start_m": [0.0, 0.0], "velocity_m_s": [0.0, 6.0]}}


@pytest.mark.slow
def test_northbound_aircraft_has_phi_half_pi_and_increasing_north(flight):
    """Agent telemetry (GLOBAL_POSITION_INT + ATTITUDE -> East-North, phi CCW from east) vs the truth.

    Eq. 15 is not rotation invariant (phi^alpha = theta * s(D)): a northbound aircraft starts a slow
    right turn as its auxiliary comes closer (the batch simulator does the same), so phi = pi/2 is
    checked at the start and agreement with the SITL's truth all along.
    """
    f = flight(vehicles=[NORTHBOUND], speedup=5.0)
    samples = []

    def take(a):
        if a.telemetry is not None and (not samples or a.telemetry.swarm_time_s > samples[-1].swarm_time_s):
            samples.append(a.telemetry)
        return samples and samples[-1].swarm_time_s - f.epoch >= 15.0

    f.wait_agent(take, "15 s of telemetry")
    t = np.array([s.swarm_time_s - f.epoch for s in samples])
    phi = np.array([s.course_ccw_from_east_rad for s in samples])
    north = np.array([s.position_m[1] for s in samples])
    # the first 3 s of the agent's telemetry, however late a loaded machine starts it: before
    # the slow turn develops
    early = t < t[0] + 3.0
    assert early.sum() >= 4, t[:5]
    assert np.all(np.abs(phi[early] - math.pi / 2) < math.radians(2)), phi[early]
    assert np.all(np.abs([s.position_m[0] for s, e in zip(samples, early) if e]) < 1.0)
    assert np.all(np.diff(north) > 0)
    v = (north[early][-1] - north[early][0]) / (t[early][-1] - t[early][0])
    assert v == pytest.approx(12.0, rel=0.05)
    # sample by sample the agent's frame is the truth's: position, phi, omega = -yaw rate
    tr = f.observer.truth()[1]
    tt = np.array([s.sim_time_s for s in tr])
    # the truth is what the SITL published and the observer heard: on a loaded machine samples
    # are lost on the way (the publisher drops under congestion; gaps of 0.1-0.2 s seen), and a
    # straight line across a gap is no truth for a rate that is changing (an engagement's roll-in
    # changes omega by 0.02 rad/s per 50 ms): compare where the truth brackets a sample within a
    # period
    k = np.clip(np.searchsorted(tt, t), 1, len(tt) - 1)
    period = np.median(np.diff(tt))
    inside = (t >= tt[0]) & (t <= tt[-1]) & (tt[k] - tt[k - 1] < 1.5 * period)
    assert inside.sum() >= 50
    t_in = t[inside]
    east_tr = np.interp(t_in, tt, [s.east_m for s in tr])
    north_tr = np.interp(t_in, tt, [s.north_m for s in tr])
    phi_tr = np.interp(t_in, tt, np.unwrap([s.phi_ccw_from_east_rad for s in tr]))
    omega_tr = -np.interp(t_in, tt, [s.yaw_rate_rad_s for s in tr])
    own = [s for s, ok in zip(samples, inside) if ok]
    assert np.max(np.hypot([s.position_m[0] for s in own] - east_tr, north[inside] - north_tr)) < 1.0
    assert np.max(np.abs(np.angle(np.exp(1j * (phi[inside] - phi_tr))))) < math.radians(1)
    assert np.max(np.abs([s.turn_rate_rad_s for s in own] - omega_tr)) < 0.02
    # the auxiliary was placed ahead on the same course (Remark 4.1): north of where it started
    first_engaged = next(s for s in f.states() if not s.status & PeerStatus.NOT_COMMANDING)
    assert abs(first_engaged.aux_position_m[0] - first_engaged.position_m[0]) < 5.0
    assert first_engaged.aux_position_m[1] - first_engaged.position_m[1] == pytest.approx(R_B_M, abs=5.0)


def test_right_bank_gives_negative_turn_rate(flight, tmp_path):
    """Positive bank (right wing down) through the agent's autopilot link: omega < 0, phi falls."""
    from sim_bridge.sitl.model import ModelParams
    from swarm_agent.autopilots.arduplane import ArduPlane
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.core.frames import GeoOrigin, bank_for_turn_rate
    from swarm_agent.transport.mavlink_link import AutopilotSettings
    from tests.swarm_agent.agent.conftest import ORIGIN, SitlProcess, sitl_args
    import time

    path = write_scenario(tmp_path / "north.toml", [NORTHBOUND])
    scenario = load_scenario(path)
    settings = AgentSettings()
    sitl = SitlProcess(sitl_args(scenario, 1, settings, 5.0, time.time(), None), tmp_path / "sitl.log")
    lat, lon, alt = (float(x) for x in ORIGIN.split(","))
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{sitl.port()}", system_id=1), GeoOrigin(lat, lon, alt))
    try:
        link.open()
        link.wait_heartbeat(30)
        link.request_streams()
        link.engage_guided()
        omega = -0.3  # clockwise = right turn
        bank = float(bank_for_turn_rate(omega, 12.0, ModelParams.turn_efficiency))  # the agent knows its airframe
        assert bank > 0
        samples = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not samples or samples[-1].swarm_time_s - samples[0].swarm_time_s < 6.0):
            for s in link.poll(timeout_s=0.05):
                samples.append(s)
            link.send_setpoint(Setpoint(0, omega, bank, 12.0, 100.0))
        assert samples and samples[-1].swarm_time_s - samples[0].swarm_time_s >= 6.0
        late = [s for s in samples if s.swarm_time_s - samples[0].swarm_time_s > 3.0]  # bank settled (tau 0.5 s)
        assert late and all(s.mode_name == "GUIDED" for s in late)
        rates = np.array([s.turn_rate_rad_s for s in late])
        assert np.all(rates < 0), rates
        assert np.median(rates) == pytest.approx(omega, rel=0.1)
        phi = np.unwrap([s.course_ccw_from_east_rad for s in late])
        assert phi[-1] < phi[0] - 0.5
    finally:
        link.close()
        sitl.stop()


def test_the_aircraft_says_what_it_does_when_setpoints_stop(tmp_path):
    """ArduPlane lets a bank setpoint lapse after 3 s and loiters at |WP_LOITER_RAD|, read from
    the SITL."""
    from swarm_agent.autopilots.arduplane import LOITER_RADIUS_EXCESS_M, ROLL_RESPONSE_S, SETPOINT_LAPSE_S, ArduPlane
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import load_scenario
    from swarm_agent.transport.mavlink_link import AutopilotSettings
    from tests.swarm_agent.agent.conftest import SitlProcess, sitl_args

    scenario = load_scenario(write_scenario(tmp_path / "north.toml", [NORTHBOUND]))
    args = sitl_args(scenario, 1, AgentSettings(), 5.0, time.time(), None, extra=("--loiter-radius=-75",))
    sitl = SitlProcess(args, tmp_path / "sitl.log")
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{sitl.port()}", system_id=1), scenario.origin)
    try:
        link.open()
        link.wait_heartbeat(30)
        bank = link.setpoint_loss()
        gcs = sitl.connect()
        gcs.param_set("FS_GCS_ENABL", 1)
        gcs.param_set("FS_LONG_ACTN", 1)  # RTL
        gcs.close()
        rtl = link.setpoint_loss()
    finally:
        link.close()
        sitl.stop()
    assert (bank.lapse_s, bank.loiter_radius_m) == (SETPOINT_LAPSE_S + ROLL_RESPONSE_S, 75.0 + LOITER_RADIUS_EXCESS_M)
    assert bank.elsewhere == ""
    assert rtl.elsewhere.startswith("FS_GCS_ENABL = 1 with FS_LONG_ACTN = 1: losing the ground station")
