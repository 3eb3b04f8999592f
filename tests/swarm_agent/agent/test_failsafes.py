"""Each failsafe of swarm_agent.agent, against a real SITL and real Zenoh sessions.

Definitions (agent.py's module docstring):

* operator mode: out of GUIDED the agent stops commanding and shares its *vehicle* position as
  its auxiliary, flagged NOT_COMMANDING; back in GUIDED it places the auxiliary anew;
* own telemetry stale: no position for ``telemetry_timeout_s`` -> stop commanding (the SITL's
  GUIDED timeout then loiters), share the last state flagged TELEMETRY_STALE;
* autopilot link lost: no heartbeat for ``heartbeat_timeout_s`` -> share the last state flagged
  AUTOPILOT_LINK_LOST (its old timestamp), reconnect, engage again;
* silent peer: stale or departed -> a ghost at its last vehicle position, never dropped, revived
  by a fresh state;
* bad peer payloads: dropped and counted by reason, the agent flies on;
* invalid configuration: the CLI exits 2 and names every problem.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import threading
import time

import pytest
import zenoh

from swarm_agent.messages import PeerState, PeerStatus, alive_key, encode_peer_state, state_key, state_prefix
from swarm_agent.transport.peers import PeerLink
from swarm_agent.config.zenoh_settings import ZenohSettings
from tests.swarm_agent.agent.conftest import GUIDED_TIMEOUT_S, PYTHON, R_B_M, REPO, SWARM_ID, VEHICLE_1, free_port, wait_until, write_scenario
from swarm_agent.autopilots import arduplane
from swarm_agent.core.neighbours import ghost_stray_m
from swarm_agent.security.keys import generate_keys
from tests.sim_bridge.sitl.sitl_harness import SitlProcess, mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TURN_RADIUS_M = 12.0**2 / (9.80665 * math.tan(math.radians(45.0)))  # 12 m/s at the 45 deg bank limit
FLAGS = PeerStatus.NOT_COMMANDING | PeerStatus.TELEMETRY_STALE | PeerStatus.AUTOPILOT_LINK_LOST


def states_after(f, t_sim: float):
    return [s for s in f.states() if s.time_s - f.epoch > t_sim]


def published(f) -> int:
    return f.inspect(lambda a: a.peers.stats()["published"])


# --- operator leaves GUIDED ----------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["FBWA", "LOITER"])
def test_operator_mode_stops_commanding_and_shares_vehicle_position(flight, mode):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    gcs = f.gcs()
    f.sleep_sim(2.0)
    assert gcs.set_mode(mode) == ACCEPTED
    f.wait_phase("NOT_COMMANDING")
    t_off, n_off = f.sim_s(), f.setpoints()
    f.sleep_sim(5.0)
    assert f.setpoints() == n_off, "setpoints sent outside GUIDED"
    assert all(s.mode == arduplane.MODE_NUMBERS[mode] for s in f.observer.truth()[1] if s.sim_time_s > t_off)
    shared = states_after(f, t_off + 0.5)
    assert len(shared) >= 20  # still publishing (20 Hz, less samples a loaded loop skips)
    for s in shared:
        assert s.status & FLAGS == PeerStatus.NOT_COMMANDING, s
        assert s.aux_position_m == s.position_m  # peers avoid where the aircraft really is
    assert [s.seq for s in shared] == sorted(s.seq for s in shared)
    # the shared vehicle position is the true one
    for s in shared[::10]:
        assert math.dist(s.position_m, f.truth_position_at(s.time_s - f.epoch)) < 1.0

    # GUIDED again is not the agent's until the operator hands it back; then the agent engages
    # again with a freshly placed auxiliary
    assert gcs.set_mode("GUIDED") == ACCEPTED
    f.sleep_sim(2.0)
    assert f.inspect(lambda a: a.phase.name) == "NOT_COMMANDING" and f.setpoints() == n_off
    assert gcs.hand_back() == ACCEPTED
    f.wait_phase("ENGAGED")
    t_on = f.sim_s()
    f.wait_agent(lambda a: a.autopilot.counters["setpoints"] > n_off + 40, "setpoints again")
    back = [s for s in states_after(f, t_on - 1.5) if not s.status & FLAGS]
    assert back, "no nominal state after re-engaging"
    assert math.dist(back[0].aux_position_m, back[0].position_m) == pytest.approx(R_B_M, abs=15.0)
    counters = f.inspect(lambda a: dict(a.counters))
    assert counters["phase_not_commanding"] == 1 and counters["phase_engaged"] == 2 and counters["handed_back"] == 1


def _wait_airspeed(f, airspeed_m_s: float, what: str) -> None:
    wait_until(lambda: abs(f.truth().airspeed_m_s - airspeed_m_s) < 0.2, what, detail=f.describe)


CRUISE_M_S = 10.0  # the SITL's AIRSPEED_CRUISE in these tests; the scenario's speed is 12 m/s


@pytest.mark.slow
def test_back_in_guided_the_agent_asks_again_for_the_speed_the_autopilot_forgot(flight):
    """ArduPlane resets its guided speed and altitude at every mode change: flown at its cruise
    airspeed, the aircraft would break the controller's constant speed V."""
    f = flight(speedup=5.0, sitl_extra=("--airspeed", str(CRUISE_M_S)))
    f.wait_phase("ENGAGED")
    _wait_airspeed(f, 12.0, "the scenario's airspeed after start-up")
    gcs = f.gcs()
    assert gcs.set_mode("LOITER") == ACCEPTED
    f.wait_phase("NOT_COMMANDING")
    _wait_airspeed(f, CRUISE_M_S, "the autopilot's cruise airspeed in LOITER")
    assert gcs.set_mode("GUIDED") == ACCEPTED
    f.sleep_sim(2.0)  # the agent knows the mode from the 1 Hz heartbeat: GUIDED first, then the hand-back
    assert gcs.hand_back() == ACCEPTED
    f.wait_phase("ENGAGED")
    _wait_airspeed(f, 12.0, "the scenario's airspeed again")
    assert f.inspect(lambda a: a.counters["speed_altitude_requests_failed"]) == 0


@pytest.mark.slow
def test_an_agent_left_to_wait_for_guided_starts_and_engages_when_an_operator_selects_it(flight):
    f = flight(speedup=5.0, agent={"engage": "wait"}, sitl_extra=("--airspeed", str(CRUISE_M_S)))
    f.sleep_sim(2.0)
    assert f.inspect(lambda a: a.phase.name) != "ENGAGED"
    assert f.gcs().set_mode("GUIDED") == ACCEPTED
    f.wait_phase("ENGAGED")
    _wait_airspeed(f, 12.0, "the scenario's airspeed once engaged")


# --- own telemetry stale -------------------------------------------------------------------


@pytest.mark.slow
def test_stale_telemetry_stops_commanding_and_the_aircraft_loiters_at_the_shared_loiter_point(flight):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    gcs = f.gcs()
    f.sleep_sim(2.0)
    gcs.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0)  # param2 = -1: off
    f.wait_phase("TELEMETRY_STALE", wall_timeout_s=20)
    n_stale = f.setpoints()
    last_time = f.inspect(lambda a: a.telemetry.swarm_time_s)
    # the agent no longer commands: the setpoints lapse after the SITL's GUIDED timeout and the
    # aircraft, still in GUIDED, loiters at the point the agent last set under it
    f.sleep_sim(GUIDED_TIMEOUT_S + 30.0)
    assert f.setpoints() == n_stale
    assert f.truth().mode == arduplane.GUIDED
    # heartbeats go on: stale telemetry, not a lost link
    assert f.inspect(lambda a: (a.autopilot.link_alive, a.phase.name)) == (True, "TELEMETRY_STALE")
    # the last state stays on the air, flagged, with its old timestamp and the loiter point
    stale = [s for s in f.states() if s.status & PeerStatus.TELEMETRY_STALE]
    assert len(stale) >= 5
    assert {s.time_s for s in stale} == {last_time}
    assert all(not s.status & PeerStatus.AUTOPILOT_LINK_LOST for s in stale)
    loiter_point, ghost_radius = stale[-1].loiter_point_m, stale[-1].ghost_radius_m
    assert math.dist(loiter_point, stale[-1].position_m) <= 12.0 * 1.0 + 1.0  # set at most a period ago
    t0 = f.sim_s()
    f.sleep_sim(10.0)
    flown = [s for s in f.observer.truth()[1] if s.sim_time_s > t0]
    # the published ghost radius is the firmware's (its 3 s lapse); this SITL's lapse is longer
    loss = arduplane.SETPOINT_LAPSE_S + arduplane.ROLL_RESPONSE_S, 80.0 + arduplane.LOITER_RADIUS_EXCESS_M
    assert ghost_radius == pytest.approx(ghost_stray_m(12.0, loss[0], 1.0, loss[1], TURN_RADIUS_M), abs=0.01)
    bound = ghost_stray_m(12.0, GUIDED_TIMEOUT_S, 1.0, 80.0, TURN_RADIUS_M)
    stray = [math.dist(loiter_point, (s.east_m, s.north_m)) for s in flown]
    assert stray and max(stray) <= bound, (max(stray), bound, loiter_point)

    # telemetry back, still GUIDED and the target still the agent's: no handoff, it commands again
    gcs.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20)
    f.wait_phase("ENGAGED", wall_timeout_s=20)
    assert f.inspect(lambda a: a.counters["handoffs"]) == 0
    f.wait_agent(lambda a: a.autopilot.counters["setpoints"] > n_stale + 20, "setpoints again")


# --- autopilot link lost -------------------------------------------------------------------


@pytest.mark.slow
def test_frozen_autopilot_link_lost_then_recovered(flight):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    f.sleep_sim(2.0)
    pid = f.sitl.proc.pid
    os.kill(pid, signal.SIGSTOP)
    try:
        f.wait_phase("LINK_LOST", wall_timeout_s=20)
        last = f.inspect(lambda a: a.telemetry)
        n_lost = f.setpoints()
        p0 = published(f)
        time.sleep(1.0)
        assert published(f) > p0 + 5  # still on the air while the autopilot is silent
        assert f.setpoints() == n_lost
    finally:
        os.kill(pid, signal.SIGCONT)
    lost = [s for s in f.states() if s.status & PeerStatus.AUTOPILOT_LINK_LOST]
    assert len(lost) >= 5
    assert {s.time_s for s in lost} == {last.swarm_time_s}  # the last known state, its old timestamp
    assert all(s.position_m == pytest.approx(last.position_m, abs=0.01) for s in lost)  # float32 on the wire
    # the agent reconnects and asks for its streams again; the aircraft is still in GUIDED with
    # the agent's target point (an autopilot frozen changes nothing), so it commands again
    f.wait_agent(lambda a: a.counters["reconnects"] >= 1 and a.phase.name == "ENGAGED", "reconnected", 60)
    assert f.inspect(lambda a: a.counters["handoffs"]) == 0
    n_back = f.setpoints()
    f.wait_agent(lambda a: a.autopilot.counters["setpoints"] > n_back + 20, "setpoints after recovery")
    assert f.truth().mode == arduplane.GUIDED
    assert not f.states()[-1].status & FLAGS


@pytest.mark.slow
def test_autopilot_restarted_on_same_port_is_reconnected(flight):
    """Kill the SITL, wait, start a new one on the same port: the agent keeps retrying and engages."""
    port = free_port()
    f = flight(speedup=5.0, sitl_extra=["--endpoint", f"tcpin:127.0.0.1:{port}"])
    f.wait_phase("ENGAGED")
    f.sitl.proc.kill()
    f.sitl.proc.wait(timeout=10)
    f.wait_phase("LINK_LOST", wall_timeout_s=20)
    # nothing listens now: reconnection attempts are refused; the loop survives them
    f.wait_agent(lambda a: a.counters["reconnects"] >= 2, "two refused reconnection attempts", 40)
    assert not f.errors
    assert f.states()[-1].status & PeerStatus.AUTOPILOT_LINK_LOST
    f.sitl = SitlProcess(f.sitl_argv, f.tmp / "sitl-restarted.log")
    # the new autopilot comes up outside GUIDED: the agent reconnects and streams, but does not
    # take the aircraft into GUIDED behind the operator's back
    f.wait_agent(lambda a: a.autopilot.link_alive and a.autopilot.mode_name not in (None, "GUIDED"), "new SITL heard", 60)
    n_before = f.setpoints()
    f.sleep_sim(3.0)
    assert f.setpoints() == n_before
    gcs = f.gcs()
    assert gcs.set_mode("GUIDED") == ACCEPTED
    f.wait_agent(lambda a: a.telemetry is not None and a.telemetry.guided, "GUIDED seen on the new SITL", 60)
    assert gcs.hand_back() == ACCEPTED
    f.wait_agent(lambda a: a.phase.name == "ENGAGED", "engaged on the new SITL", 60)
    n = f.setpoints()
    f.wait_agent(lambda a: a.autopilot.counters["setpoints"] > n + 20, "setpoints to the new SITL")
    assert f.truth().mode == arduplane.GUIDED


# --- silent peers --------------------------------------------------------------------------


class FakePeer:
    """Vehicle 2 as seen on Zenoh: a PeerLink publishing a fixed state at 50 Hz wall while on."""

    def __init__(self, f, position=(-1200.0, 900.0), aux=(-1200.0, 1200.0), seq0: int = 0):
        self.f = f
        self.position, self.aux = position, aux
        self.link = PeerLink(ZenohSettings(mode="peer", connect=(f.agent_endpoint,)), SWARM_ID, 2).open()
        assert self.link.wait_for_peers([1], 20), "agent's liveliness token never seen"
        self.seq = seq0
        self.on = threading.Event()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.done.is_set():
            if self.on.is_set():
                self.seq += 1
                t = self.f.epoch + max(self.f.sim_s(), 0.0)
                self.link.publish(PeerState(2, self.seq, t, self.position, self.aux, 0.0, 12.0))
            time.sleep(0.02)

    def close(self):
        self.done.set()
        self.thread.join(timeout=5)
        self.link.close()


def heard_2(a):
    """The view of vehicle 2 if it is a normal (not ghost) neighbour right now, else None."""
    v = view_of_2(a)
    return v if v is not None and not v[0] else None


def view_of_2(a):
    """(ghost, aux, position, age) of vehicle 2 in the agent's neighbour view, or None."""
    v = a.table.neighbours(a.swarm_now_s(), a.telemetry.position_m)
    ids = list(v.vehicle_ids)
    if 2 not in ids:
        return None
    k = ids.index(2)
    return bool(v.ghost[k]), tuple(v.aux_position_m[k]), tuple(v.position_m[k]), float(v.ages_s[k])


@pytest.fixture
def fake_peer():
    made = []

    def make(f, **kw):
        p = FakePeer(f, **kw)
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()


@pytest.mark.slow
def test_stale_peer_becomes_a_ghost_at_its_vehicle_position_until_heard(flight, fake_peer):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    peer = fake_peer(f)
    peer.on.set()
    ghost, aux, pos, _ = f.wait_agent(heard_2, "vehicle 2 as a normal neighbour")
    assert aux == pytest.approx(peer.aux) and pos == pytest.approx(peer.position)

    peer.on.clear()  # silent, token still held: stale after peer_stale_after_s (0.5 s swarm time)
    f.wait_agent(lambda a: (view_of_2(a) or (False,))[0], "vehicle 2 a ghost")  # sticky from here
    ages = []
    for _ in range(3):  # never dropped by age: still there, at its vehicle position, older each time
        f.sleep_sim(3.0)
        ghost, aux, pos, age = f.inspect(view_of_2)
        assert ghost and aux == pytest.approx(peer.position) and pos == pytest.approx(peer.position)
        ages.append(age)
    assert ages == sorted(ages) and ages[-1] > 8.0
    stats = f.inspect(lambda a: a.table.stats())
    assert stats["peers"] == 1 and stats["ghosts"] == 1 and stats["ghost_transitions"] >= 1

    peer.on.set()  # a fresh state revives it
    ghost, aux, _, _ = f.wait_agent(heard_2, "vehicle 2 revived")
    assert aux == pytest.approx(peer.aux)
    assert f.inspect(lambda a: a.table.stats()["revived"]) >= 1
    assert f.inspect(lambda a: a.phase.name) == "ENGAGED"


@pytest.mark.slow
def test_departed_peer_stays_a_ghost_and_a_restart_revives_it(flight, fake_peer):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    peer = fake_peer(f)
    peer.on.set()
    f.wait_agent(heard_2, "vehicle 2 as a normal neighbour")
    peer.close()  # the agent process of vehicle 2 stops: its liveliness token goes
    f.wait_agent(lambda a: a.table.stats()["departures"] == 1, "departure of vehicle 2")
    ghost, aux, pos, _ = f.inspect(view_of_2)
    assert ghost and aux == pytest.approx(peer.position)
    f.sleep_sim(5.0)
    ghost, aux, _, age = f.inspect(view_of_2)
    assert ghost and aux == pytest.approx(peer.position) and age > 4.0

    # vehicle 2's agent restarts: seq counts from 1 again, time is newer -> accepted
    again = fake_peer(f, aux=(-1200.0, 1250.0))
    again.on.set()
    ghost, aux, _, _ = f.wait_agent(heard_2, "restarted vehicle 2 revived")
    assert aux == pytest.approx(again.aux)
    stats = f.inspect(lambda a: a.table.stats())
    assert stats["restarts"] >= 1 and stats["revived"] >= 1 and stats["peers"] == 1


# --- bad peer payloads ---------------------------------------------------------------------


def _raw_session(endpoint: str):
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _good(vid=2, seq=1, t=0.0, pos=(-1200.0, 900.0), **kw) -> bytes:
    return encode_peer_state(PeerState(vid, seq, t, pos, kw.get("aux", pos), 0.0, 12.0, kw.get("status", 0)))


@pytest.mark.slow
def test_bad_peer_payloads_are_dropped_and_counted_while_flying(flight):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    good = _good()
    wrong_version = good[:4] + bytes([1]) + good[5:]
    unknown_status = good[:5] + bytes([0x80]) + good[6:]
    nan_state = encode_peer_state(PeerState(2, 5, 0.0, (math.nan, 0.0), (0.0, 0.0), 0.0, 12.0))
    zero_id = struct.pack("<4sBBHIId9f", b"SWPS", 2, 0, 0, 0, 1, 0.0, 0, 0, 0, 0, 0, 12.0, 0, 0, 0)
    prefix = state_prefix(SWARM_ID)
    puts = [
        (prefix + "2", b"garbage", "size"),
        (prefix + "2", b"\x00" * 5000, "size"),
        (prefix + "2", b"XXXX" + good[4:], "magic"),
        (prefix + "2", wrong_version, "version"),
        (prefix + "2", unknown_status, "status"),
        (prefix + "2", nan_state, "non_finite"),
        (prefix + "2", _good(pos=(5e6, 0.0)), "range"),
        (prefix + "2", zero_id, "vehicle_id"),
        (prefix + "two", good, "key"),
        (prefix + "3", good, "id_mismatch"),
        (prefix + "1", _good(vid=1), "own_id"),  # someone else publishing under our id
        (prefix + "2", _good(vid=1), "own_id"),
    ]
    expected = {}
    for _, _, reason in puts:
        expected[reason] = expected.get(reason, 0) + 1
    n0 = f.setpoints()
    session = _raw_session(f.agent_endpoint)
    try:
        seen = threading.Event()
        sub = session.liveliness().declare_subscriber(
            alive_key(SWARM_ID, 1), lambda s: seen.set(), history=True)
        assert seen.wait(20), "agent's liveliness token never seen"
        for key, payload, _ in puts:
            session.put(key, payload)
        session.put(state_key("other-swarm", 2), good)  # another swarm: never even delivered
        dropped = wait_until(
            lambda: (lambda d: d if all(d[k] >= v for k, v in expected.items()) else None)(
                f.inspect(lambda a: a.peers.stats()["dropped"])),
            "every bad payload counted", 30, detail=f.describe)
        assert {k: v for k, v in dropped.items() if v} == expected
        assert f.inspect(lambda a: a.table.stats()["peers"]) == 0
        # a valid state still gets through afterwards
        session.put(prefix + "2", _good(seq=9, t=f.epoch + f.sim_s()))
        f.wait_agent(lambda a: a.table.stats()["peers"] == 1, "the valid state in the table", 30)
        assert f.inspect(lambda a: a.peers.stats()["delivered"]) == 1
        sub.undeclare()
    finally:
        session.close()
    # and the aircraft is still flown
    f.wait_agent(lambda a: a.autopilot.counters["setpoints"] > n0 + 40, "setpoints after the bad payloads")
    assert f.inspect(lambda a: a.phase.name) == "ENGAGED"
    assert f.truth().mode == arduplane.GUIDED


# --- invalid configuration -----------------------------------------------------------------


def run_cli(*args: str, timeout: float = 60.0):
    return subprocess.run([PYTHON, "-m", "swarm_agent.cli", *args, "--mavlink", "tcp:127.0.0.1:9"],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout)


def test_invalid_agent_section_exits_2_naming_each_error(tmp_path):
    path = write_scenario(tmp_path / "bad.toml", [VEHICLE_1],
                          agent={"bogus_key": 1, "setpoint_mode": "heading", "control_rate_hz": -1.0})
    proc = run_cli("--config", str(path), "--vehicle", "1")
    assert proc.returncode == 2, proc.stderr
    for text in ("agent.bogus_key: unknown key", "[retired] agent.setpoint_mode: retired: the turn is asked for as a bank",
                 "agent.control_rate_hz", "3 problem(s)"):
        assert text in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("override, names", [
    ("swarm.safe_distance_m=-5", ["swarm.safe_distance_m", "radius_order"]),
    ("vehicle_types.uav.kappa_o_m_s=50", ["kappa_o", "vehicles[id=1]"]),
    ("agent.engage=sometimes", ["agent.engage"]),
    ("agent.mission_start_s=\"soon\"", ["mission_start_s"]),
])
def test_invalid_scenario_value_exits_2_naming_it(tmp_path, override, names):
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = run_cli("--config", str(path), "--vehicle", "1", "--set", override)
    assert proc.returncode == 2, proc.stderr
    for name in names:
        assert name in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unknown_vehicle_exits_2(tmp_path):
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = run_cli("--config", str(path), "--vehicle", "7")
    assert proc.returncode == 2 and "no vehicle 7" in proc.stderr


def test_non_finite_mission_start_exits_2(tmp_path):
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = run_cli("--config", str(path), "--vehicle", "1", "--mission-start", "nan")
    assert proc.returncode == 2, proc.stderr
    assert "mission_start" in proc.stderr and "Traceback" not in proc.stderr


def test_with_peer_auth_on_and_no_keys_the_agent_exits_2_naming_both_options(tmp_path):
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = run_cli("--config", str(path), "--vehicle", "1")
    assert proc.returncode == 2, proc.stderr
    assert "--peer-key and --peer-roster" in proc.stderr and "Traceback" not in proc.stderr


def test_a_key_file_others_may_read_stops_the_agent_with_exit_2(tmp_path):
    generate_keys([1], tmp_path / "keys")
    (tmp_path / "keys/vehicle-1.key").chmod(0o644)
    path = write_scenario(tmp_path / "s.toml", [VEHICLE_1])
    proc = run_cli("--config", str(path), "--vehicle", "1", "--peer-key", str(tmp_path / "keys/vehicle-1.key"),
                   "--peer-roster", str(tmp_path / "keys/roster.toml"))
    assert proc.returncode == 2, proc.stderr
    assert "key_permissions" in proc.stderr and "chmod 600" in proc.stderr


# --- streams set lower by someone else -----------------------------------------------------


@pytest.mark.slow
def test_positions_slowed_by_a_ground_station_are_asked_for_again_at_the_control_rate(flight):
    f = flight(speedup=5.0)
    f.wait_phase("ENGAGED")
    gcs = f.gcs()
    gcs.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 4)  # the link's stream, shared
    f.wait_agent(lambda a: a.counters["streams_slow"] >= 1, "the slow stream noticed")
    f.sleep_sim(2.0)  # the agent's requests answered
    gcs.drain()  # what queued up meanwhile
    positions = gcs.collect(3.0, "GLOBAL_POSITION_INT")
    assert len(positions) >= 0.8 * 20.0 * 3.0  # the link's stream back at the control rate
    counters = f.inspect(lambda a: dict(a.counters))
    assert counters.get("stream_requests_failed", 0) == 0 and f.inspect(lambda a: a.phase.name) == "ENGAGED"

