"""Protocol tests against the SITL subprocess: identity, modes, arming, commands, streams, params."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_harness import heading_diff_deg

from sim_bridge.sitl.model import ModelParams
from swarm_agent.autopilots.arduplane import MODE_NUMBERS
from swarm_agent.core.frames import CMAC

G = 9.80665
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def fast_streams(c, hz: float = 10.0) -> None:
    for msg_id in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_VFR_HUD,
                   mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        c.set_interval(msg_id, hz)


def test_heartbeat_identity(sitl_factory):
    proc = sitl_factory("--speedup", "10", "--sysid", "7")
    c = proc.connect()
    sitl_factory.clients.append(c)
    hb = c.recv_type("HEARTBEAT")
    assert hb.get_srcSystem() == 7
    assert hb.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
    assert hb.type == mavlink.MAV_TYPE_FIXED_WING
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == mavlink.PLANE_MODE_MANUAL
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert c.conn.mavlink20()
    assert c.conn.flightmode == "MANUAL"


def test_autopilot_version_home_and_mission(sitl):
    _, c = sitl
    assert c.command_long(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == ACCEPTED
    av = c.recv_type("AUTOPILOT_VERSION")
    for cap in (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT, mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET):
        assert av.capabilities & cap
    assert c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    c.recv_type("AUTOPILOT_VERSION")
    assert c.command_long(mavlink.MAV_CMD_GET_HOME_POSITION) == ACCEPTED
    home = c.recv_type("HOME_POSITION")
    assert abs(home.latitude / 1e7 - CMAC.lat_deg) < 1e-6  # ArduPilot SITL's default home
    c.mav.mission_request_list_send(c.sysid, 1)
    assert c.recv_type("MISSION_COUNT").count == 0  # an empty mission (home, item 0, is asked for alone)
    c.mav.timesync_send(0, 123456)
    ts = c.recv_type("TIMESYNC", pred=lambda m: m.ts1 == 123456)
    assert ts.tc1 > 0
    st = c.recv_type("SYSTEM_TIME")
    assert abs(ts.tc1 / 1e6 - st.time_boot_ms) < 5000


def test_mode_change_acked_and_visible_in_heartbeat(sitl):
    _, c = sitl
    assert c.set_mode("GUIDED") == ACCEPTED
    hb = c.wait_mode("GUIDED")
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    c.mav.set_mode_send(c.sysid, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavlink.PLANE_MODE_LOITER)
    assert c._ack(mavlink.MAV_CMD_DO_SET_MODE, 5.0) == ACCEPTED
    c.wait_mode("LOITER")
    assert c.command_long(mavlink.MAV_CMD_DO_SET_MODE, 1, mavlink.PLANE_MODE_QRTL) == mavlink.MAV_RESULT_FAILED
    assert c.command_long(mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.PLANE_MODE_GUIDED) == mavlink.MAV_RESULT_DENIED
    assert c.recv_type("HEARTBEAT").custom_mode == mavlink.PLANE_MODE_LOITER


def test_arm_and_disarm(sitl):
    _, c = sitl
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    hb = c.wait(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                10, "armed")
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    assert c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
    c.wait(lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
           10, "disarmed")


def _turn_to(c, heading_deg: float, lat_accel: float):
    return c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, mavlink.HEADING_TYPE_HEADING,
                         heading_deg, lat_accel)


def test_change_heading_outside_guided_fails(sitl):
    _, c = sitl
    assert _turn_to(c, 90, 5) == mavlink.MAV_RESULT_FAILED


@pytest.mark.slow
def test_change_heading_turns_short_way_within_limit_and_settles(sitl_factory):
    proc = sitl_factory("--speedup", "20", "--guided-timeout", "0", "--heading-deg", "0", "--airspeed", "20")
    c = proc.connect()
    sitl_factory.clients.append(c)
    fast_streams(c)
    assert c.set_mode("GUIDED") == ACCEPTED
    c.wait_mode("GUIDED")
    # GUIDED starts with a clockwise loiter: wait for a heading near north before the test turn
    c.mav.set_attitude_target_send(0, c.sysid, 1, 198, [1, 0, 0, 0], 0, 0, 0, 0)
    c.wait_heading(0, tol_deg=30, sim_timeout_s=60)
    assert _turn_to(c, 0, 20) == ACCEPTED
    c.wait_heading(0, tol_deg=1, sim_timeout_s=30)

    lat_accel = 4.0
    max_rate = math.degrees(ModelParams.turn_efficiency * lat_accel / 20.0)  # psi_dot <= eta a_lat / V
    assert _turn_to(c, 300, lat_accel) == ACCEPTED  # short way: left, through 330
    atts = c.collect(25.0, "ATTITUDE")
    headings = [(a.time_boot_ms / 1000.0, math.degrees(a.yaw) % 360.0) for a in atts]
    assert all(h <= 2.0 or h >= 299.0 for _, h in headings), "turned the long way"
    rates = [heading_diff_deg(h2, h1) / (t2 - t1) for (t1, h1), (t2, h2) in zip(headings, headings[1:])
             if t2 > t1]
    assert min(rates) < -0.8 * max_rate  # it does turn left at about the limit
    assert max(abs(r) for r in rates) <= max_rate * 1.02
    assert max(abs(math.degrees(a.roll)) for a in atts) <= math.degrees(math.atan(lat_accel / G)) + 0.1
    assert abs(heading_diff_deg(headings[-1][1], 300)) < 1.0  # settled

    assert _turn_to(c, 90, 10.0) == ACCEPTED  # 150 deg to the right: clockwise
    hud = c.wait_heading(90, tol_deg=0.5, sim_timeout_s=40)
    pos = c.recv_type("GLOBAL_POSITION_INT")
    assert pos.vy > 1900 and abs(pos.vx) < 100  # flying east (NED velocity)
    assert abs(pos.hdg - 9000) < 100 and hud.heading in (89, 90, 91)


def test_change_heading_bad_values_denied(sitl):
    _, c = sitl
    assert c.set_mode("GUIDED") == ACCEPTED
    for p1, p2, p3 in ((1, 360, 5), (1, -1, 5), (1, math.nan, 5), (1, math.inf, 5), (2, 90, 5), (1, 90, math.nan)):
        assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, p1, p2, p3) == mavlink.MAV_RESULT_DENIED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 22) == ACCEPTED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 99) == mavlink.MAV_RESULT_DENIED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=150.0) == ACCEPTED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=math.nan) == mavlink.MAV_RESULT_DENIED
    c.wait(lambda m: m.get_type() == "VFR_HUD" and abs(m.airspeed - 22) < 0.1, 20, "airspeed 22")
    c.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.relative_alt - 150000) < 500, 40, "alt 150")


def test_a_mode_change_forgets_the_guided_speed_and_altitude_as_arduplane_does(sitl):
    _, c = sitl
    fast_streams(c)
    assert c.set_mode("GUIDED") == ACCEPTED
    assert c.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 26) == ACCEPTED
    c.wait(lambda m: m.get_type() == "VFR_HUD" and abs(m.airspeed - 26) < 0.1, 20, "airspeed 26")
    assert c.set_mode("LOITER") == ACCEPTED and c.set_mode("GUIDED") == ACCEPTED
    c.wait(lambda m: m.get_type() == "VFR_HUD" and abs(m.airspeed - 20) < 0.1, 20, "cruise airspeed 20 again")


@pytest.mark.slow
def test_bank_setpoint_gives_the_turn_of_the_fitted_airframe(sitl_factory):
    proc = sitl_factory("--speedup", "5", "--airspeed", "20")
    c = proc.connect()
    sitl_factory.clients.append(c)
    fast_streams(c)
    assert c.set_mode("GUIDED") == ACCEPTED
    c.wait_mode("GUIDED")
    for bank_deg in (20.0, -20.0):
        b = math.radians(bank_deg)
        q = [math.cos(b / 2), math.sin(b / 2), 0.0, 0.0]
        samples = []
        end_sim = c.sim_s + 8.0
        while c.sim_s < end_sim:
            c.mav.set_attitude_target_send(0, c.sysid, 1, 198, q, 0, 0, 0, 0)
            samples += c.collect(0.1, "ATTITUDE")
        settled = [a for a in samples if a.time_boot_ms / 1000.0 > end_sim - 4.0]
        assert all(abs(a.roll - b) < math.radians(0.5) for a in settled)
        (t1, y1), (t2, y2) = [(a.time_boot_ms / 1000.0, math.degrees(a.yaw)) for a in (settled[0], settled[-1])]
        rate = math.radians(heading_diff_deg(y2, y1)) / (t2 - t1)
        # positive bank: heading increases (clockwise), at the turn efficiency fitted to ArduPlane's
        expected = ModelParams.turn_efficiency * G * math.tan(b) / 20.0
        assert math.copysign(1, rate) == math.copysign(1, bank_deg)
        assert abs(rate - expected) < 0.03 * abs(expected)
        # ATTITUDE reports body rates: yawspeed = psi_dot cos(bank)
        assert abs(settled[-1].yawspeed - expected * math.cos(b)) < 0.02 * abs(expected)


@pytest.mark.slow
def test_a_lapsed_bank_stream_flies_back_to_the_guided_point_still_guided_and_silently(sitl_factory):
    proc = sitl_factory("--speedup", "10", "--guided-timeout", "2")
    c = proc.connect()
    sitl_factory.clients.append(c)
    fast_streams(c, 5)
    assert c.set_mode("GUIDED") == ACCEPTED
    c.wait_mode("GUIDED")
    entry = c.recv_type("GLOBAL_POSITION_INT")
    said = list(c.statustexts)
    q = [math.cos(0.0), math.sin(0.0), 0, 0]  # wings level: away from the entry point
    for _ in range(100):
        c.mav.set_attitude_target_send(0, c.sysid, 1, 198, q, 0, 0, 0, 0)
        c.sleep_sim(0.2)
    pts = [(m.lat / 1e7, m.lon / 1e7) for m in c.collect(110.0, "GLOBAL_POSITION_INT")]
    lat0, lon0 = entry.lat / 1e7, entry.lon / 1e7
    en = [((lon - lon0) * 111320 * math.cos(math.radians(lat0)), (lat - lat0) * 110540) for lat, lon in pts]
    assert math.hypot(*en[0]) > 300.0  # 20 s at 20 m/s away
    lap = en[-130:]  # the last 26 s: a lap of an 80 m loiter at 20 m/s
    centre = (sum(e for e, _ in lap) / len(lap), sum(n for _, n in lap) / len(lap))
    assert math.hypot(*centre) < 30.0, centre  # back where GUIDED was entered (sampled up to 1 s late)
    radii = [math.hypot(e - centre[0], n - centre[1]) for e, n in lap]
    assert 0.8 * 80.0 < min(radii) and max(radii) < 1.2 * 80.0, (min(radii), max(radii))  # WP_LOITER_RAD
    hb = c.recv_type("HEARTBEAT")
    assert hb.custom_mode == mavlink.PLANE_MODE_GUIDED and hb.system_status != mavlink.MAV_STATE_CRITICAL
    assert c.statustexts == said  # as the firmware: not a word
    assert c.last["ATTITUDE"].roll <= math.radians(45.01)


@pytest.mark.slow
def test_stream_rates_follow_requests(sitl):
    _, c = sitl
    c.sleep_sim(1.0)

    def rate(msg_type: str, seconds: float = 5.0) -> float:
        msgs = c.collect(seconds + 1.0, msg_type)
        times = [m.time_boot_ms for m in msgs]
        t0 = times[0]
        return len([t for t in times if t0 <= t < t0 + seconds * 1000]) / seconds

    assert abs(rate("ATTITUDE") - 1.0) < 0.25  # default 1 Hz
    c.mav.request_data_stream_send(c.sysid, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 10, 1)
    c.sleep_sim(0.5)
    assert abs(rate("ATTITUDE") - 10.0) < 0.5
    c.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 4.0)
    c.sleep_sim(0.5)
    assert abs(rate("ATTITUDE") - 4.0) < 0.5
    assert c.command_long(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE) == ACCEPTED
    assert c.recv_type("MESSAGE_INTERVAL").interval_us == 250000
    c.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 0)  # -1: off
    c.sleep_sim(0.5)
    assert c.collect(3.0, "ATTITUDE") == []
    assert c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1e5) == mavlink.MAV_RESULT_DENIED
    assert c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ATTITUDE) == ACCEPTED
    c.recv_type("ATTITUDE")


def test_parameter_list_read_set(sitl):
    _, c = sitl
    c.mav.param_request_list_send(c.sysid, 1)
    first = c.recv_type("PARAM_VALUE")
    values = {first.param_index: first}
    while len(values) < first.param_count:
        m = c.recv_type("PARAM_VALUE")
        values[m.param_index] = m
    names = {m.param_id: m.param_value for m in values.values()}
    for name in ("SYSID_THISMAV", "ROLL_LIMIT_DEG", "AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX",
                 "SIM_ROLL_TC", "STAT_RX_DROPPED"):
        assert name in names
    assert names["SYSID_THISMAV"] == 1 and names["ROLL_LIMIT_DEG"] == 45
    assert c.param_get("AIRSPEED_CRUISE") == 20.0
    c.mav.param_request_read_send(c.sysid, 1, b"", 0)
    assert c.recv_type("PARAM_VALUE").param_index == 0
    assert c.param_set("ROLL_LIMIT_DEG", 30.0) == 30.0
    assert c.param_get("ROLL_LIMIT_DEG") == 30.0
    assert c.param_set("ROLL_LIMIT_DEG", 120.0) == 30.0  # refused: the reply carries the old value
    assert c.param_set("SYSID_THISMAV", 9) == 1  # read-only
    assert c.param_get("STAT_PARAM_BAD") == 2
    # the new roll limit holds a larger bank setpoint at 30 degrees
    assert c.set_mode("GUIDED") == ACCEPTED
    c.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 10)
    b = math.radians(40)
    for _ in range(30):
        c.mav.set_attitude_target_send(0, c.sysid, 1, 198, [math.cos(b / 2), math.sin(b / 2), 0, 0], 0, 0, 0, 0)
        c.sleep_sim(0.2)
    assert abs(math.degrees(c.last["ATTITUDE"].roll) - 30.0) < 0.2


def test_speedup_runs_sim_time_faster(sitl_factory):
    import time

    k = 8.0
    epoch = time.time() - 100.0  # simulated time is k x the wall seconds since the epoch
    started = time.time()
    proc = sitl_factory("--speedup", str(k), "--start-epoch", str(epoch))
    c = proc.connect()
    sitl_factory.clients.append(c)
    sim_s = []
    for _ in range(3):
        sim_s.append(c.recv_type("SYSTEM_TIME").time_boot_ms / 1000.0)
        assert sim_s[-1] <= k * (time.time() - epoch) + 0.05  # never ahead of it
    assert sim_s[0] >= k * (started - epoch) - 0.05  # started at it, however slowly: 800 s in, not 100 s
    assert sim_s == sorted(sim_s) and sim_s[-1] > sim_s[0]


@pytest.mark.slow
def test_shared_start_epoch(sitl_factory):
    import time

    epoch = time.time() - 100.0
    procs = [sitl_factory("--speedup", "1", "--start-epoch", str(epoch), "--sysid", str(i)) for i in (1, 2)]
    for p in procs:
        c = p.connect()
        sitl_factory.clients.append(c)
        st = c.recv_type("SYSTEM_TIME")
        assert 95_000 < st.time_boot_ms < 160_000  # sim time counts from the shared epoch
        assert abs(st.time_unix_usec / 1e6 - (epoch + st.time_boot_ms / 1000.0)) < 0.01


def test_several_aircraft_in_one_process(sitl_factory):
    proc = sitl_factory("--speedup", "5", "--count", "2", "--sysid", "11", "--start", "0,0", "--start", "500,0",
                        count=2)
    assert set(proc.endpoints) == {11, 12}
    for sysid in (11, 12):
        c = proc.connect(sysid)
        sitl_factory.clients.append(c)
        assert c.hb.get_srcSystem() == sysid
        assert c.set_mode("GUIDED") == ACCEPTED


def test_aircraft_in_one_process_take_a_system_id_each_when_given_one_each(sitl_factory):
    proc = sitl_factory("--speedup", "5", "--count", "2", "--sysid", "7", "--sysid", "3", "--start", "0,0",
                        "--start", "500,0", count=2)
    assert set(proc.endpoints) == {7, 3}
    c = proc.connect(3)
    sitl_factory.clients.append(c)
    assert c.hb.get_srcSystem() == 3


@pytest.mark.parametrize("sysids, message", [(("1", "2"), "once per aircraft"), (("4", "4", "4"), "repeat")])
def test_system_ids_that_do_not_fit_the_aircraft_are_refused(sysids, message):
    from sim_bridge.sitl.cli import build_parser, vehicle_configs

    argv = ["--count", "3"] + [arg for sysid in sysids for arg in ("--sysid", sysid)]
    with pytest.raises(SystemExit, match=message):
        vehicle_configs(build_parser().parse_args(argv))


def test_each_aircraft_starts_with_the_key_in_its_key_store(tmp_path):
    from sim_bridge.sitl.cli import build_parser, vehicle_configs
    from swarm_agent.config.signing_key import write_key_file

    key = bytes(range(1, 33))
    write_key_file(tmp_path / "4.key", key)
    configs = vehicle_configs(build_parser().parse_args(
        ["--count", "2", "--sysid", "4", "--signing-key-store", str(tmp_path / "{sysid}.key")]))
    assert [(c.signing_key, c.signing_key_store) for c in configs] == [
        (key, str(tmp_path / "4.key")), (None, str(tmp_path / "5.key"))]


@pytest.mark.parametrize("argv, message", [(["--signing-key", "pass"], "not with --signing-key"),
                                           (["--count", "2"], "needs {sysid}")])
def test_a_key_store_beside_another_key_or_shared_by_aircraft_is_refused(tmp_path, argv, message):
    from sim_bridge.sitl.cli import build_parser, vehicle_configs

    with pytest.raises(SystemExit, match=message):
        vehicle_configs(build_parser().parse_args([*argv, "--signing-key-store", str(tmp_path / "store.key")]))


def test_a_key_store_others_may_read_is_refused(tmp_path):
    from sim_bridge.sitl.cli import build_parser, vehicle_configs
    from swarm_agent.config.signing_key import write_key_file

    store = tmp_path / "store.key"
    write_key_file(store, bytes(range(1, 33)))
    store.chmod(0o644)
    with pytest.raises(SystemExit, match=r"--signing-key-store: .* may be read or written by group or others"):
        vehicle_configs(build_parser().parse_args(["--signing-key-store", str(store)]))


@pytest.mark.parametrize("swarm_id", ["a b", "a/b", "s*", ""])
def test_a_swarm_id_that_is_not_one_key_chunk_is_refused(swarm_id, capsys):
    from sim_bridge.sitl.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--swarm-id", swarm_id])
    assert "--swarm-id: one key chunk" in capsys.readouterr().err


def test_mode_names_as_pymavlink_reads_them(sitl):
    _, c = sitl
    for name in ("GUIDED", "LOITER", "RTL", "FBWA", "AUTO", "MANUAL"):
        assert c.set_mode(name) == ACCEPTED
        c.wait_mode(name)
        c.recv_type("HEARTBEAT")
        assert c.conn.flightmode == name
    assert MODE_NUMBERS["GUIDED"] == mavlink.PLANE_MODE_GUIDED


@pytest.mark.slow
def test_reposition_switches_to_guided_and_flies_to_the_point(sitl):
    _, c = sitl
    c.set_interval(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5)
    lat, lon = -35.363262 + 0.01, 149.165237  # ~1.1 km north of home
    assert c.command_int(mavlink.MAV_CMD_DO_REPOSITION, -1, 0, x=int(lat * 1e7), y=int(lon * 1e7),
                         z=120.0) == mavlink.MAV_RESULT_FAILED  # not GUIDED and no mode-change flag
    assert c.command_int(mavlink.MAV_CMD_DO_REPOSITION, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                         x=int(lat * 1e7), y=int(lon * 1e7), z=120.0) == ACCEPTED
    c.wait_mode("GUIDED")
    c.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.lat / 1e7 - lat) < 0.0015
           and abs(m.relative_alt - 120000) < 1000, 120, "arrival at the guided point")
