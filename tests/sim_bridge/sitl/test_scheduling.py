"""SITL scheduling: phase-locked telemetry streams and coalesced writes."""

from __future__ import annotations

import math
import socket

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl.streams import StreamScheduler, phase_for_sysid
from sim_bridge.sitl.transport import Endpoint, RxStats, StatsLog

GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
DT = 0.01


def _send_times(scheduler: StreamScheduler, start_s: float, end_s: float) -> list[float]:
    out, k = [], round(start_s / DT)
    while k * DT < end_s:
        if GPI in scheduler.due(k * DT):
            out.append(round(k * DT, 6))
        k += 1
    return out


@given(st.integers(1, 255), st.floats(0.0, 30.0))
def test_a_stream_is_due_on_its_phase_whenever_it_was_requested(sysid, requested_s):
    s = StreamScheduler(phase_for_sysid(sysid))
    s.set_interval(GPI, 0.05, requested_s)
    times = _send_times(s, requested_s, requested_s + 1.0)
    assert len(times) in (19, 20, 21)
    phase = phase_for_sysid(sysid) * 0.05
    for t in times:  # each at the first physics step at or after k*interval + phase
        assert ((t - phase) % 0.05 < DT + 1e-6) or ((t - phase) % 0.05 > 0.05 - 1e-6)
    assert all(0.05 - 1e-6 <= b - a <= 0.05 + DT + 1e-6 for a, b in zip(times, times[1:]))


def test_consecutive_sysids_spread_their_telemetry_over_the_period():
    slots = []
    for sysid in range(1, 9):
        s = StreamScheduler(phase_for_sysid(sysid))
        s.set_interval(GPI, 0.05, 0.0)
        slots.append(round((_send_times(s, 0.0, 0.2)[0] % 0.05) / DT))
    counts = [slots.count(k) for k in range(5)]
    assert max(counts) <= 2, slots  # 8 aircraft over 5 physics steps: at most 2 at once


_CHANGE = st.tuples(st.sampled_from([GPI, mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_HEARTBEAT]),
                    st.one_of(st.none(), st.floats(0.01, 2.0)))


@given(st.lists(st.tuples(st.floats(0.0, 0.5), st.one_of(st.none(), _CHANGE)), max_size=40))
def test_the_soonest_message_kept_is_always_the_earliest_due_and_due_sends_the_same(steps):
    s = StreamScheduler(0.3)
    now = 0.0
    for gap_s, change in steps:
        now += gap_s
        if change is not None:
            s.set_interval(change[0], change[1], now)
        expected = sorted(m for m, due in s.next_due_s.items() if now + 1e-9 >= due)
        assert sorted(s.due(now)) == expected
        assert s.soonest_s() == (min(s.next_due_s.values()) if s.next_due_s else None)


def test_a_phase_outside_zero_to_one_is_refused():
    with pytest.raises(ValueError, match="phase_fraction"):
        StreamScheduler(1.0)


def test_coalesced_messages_leave_in_one_write_and_in_order():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.5)
    ep = Endpoint(f"udpout:127.0.0.1:{rx.getsockname()[1]}", StatsLog(RxStats(), "test"))
    try:
        with ep.coalesced():
            ep.send(b"first")
            with ep.coalesced():  # nested blocks send with the outer one
                ep.send(b"second")
            rx.setblocking(False)
            with pytest.raises(BlockingIOError):
                rx.recv(100)  # nothing has left yet
            rx.settimeout(0.5)
        assert rx.recv(100) == b"firstsecond"  # one datagram
        ep.send(b"third")
        assert rx.recv(100) == b"third"
    finally:
        rx.close()
        ep.close()


def test_the_runner_sleeps_until_the_step_that_sends_the_next_telemetry():
    import time

    from sim_bridge.sitl.clock import SimClock
    from sim_bridge.sitl.config import VehicleConfig
    from sim_bridge.sitl.runner import SitlRunner

    clock = SimClock(speedup=2.0, epoch_unix_s=time.time() - 10.0)
    runner = SitlRunner([VehicleConfig(sysid=3, endpoint="tcpin:127.0.0.1:0")], clock, truth_rate_hz=0)
    try:
        vehicle = runner.vehicles[0]
        for msg_id in list(vehicle.streams.next_due_s):
            vehicle.streams.set_interval(msg_id, None, clock.sim_s)
        for _ in range(clock.steps_due()):
            runner._step()
        vehicle.streams.set_interval(GPI, 0.05, clock.sim_s)
        due_step = math.ceil(vehicle.streams.next_due_s[GPI] / clock.dt_s - 1e-6)  # first step at or after it
        wake_wall_s = clock.epoch_unix_s + (due_step + 1) * clock.dt_s / clock.speedup
        before = clock.wall_now_s()
        sleep_s = runner._wall_s_until_next_output()
        after = clock.wall_now_s()
        assert max(0.0, wake_wall_s - after) <= sleep_s <= max(0.0, wake_wall_s - before)
        assert wake_wall_s - before <= (0.05 + clock.dt_s) / clock.speedup  # within one period and a step
    finally:
        runner.close()


def test_the_aircraft_of_one_process_send_at_the_phase_of_its_first_and_processes_keep_theirs():
    import time

    from sim_bridge.sitl.clock import SimClock
    from sim_bridge.sitl.config import VehicleConfig
    from sim_bridge.sitl.runner import SitlRunner

    clock = SimClock(speedup=1.0, epoch_unix_s=time.time())
    runners = [SitlRunner([VehicleConfig(sysid=sysid, endpoint="tcpin:127.0.0.1:0") for sysid in ids], clock,
                          truth_rate_hz=0) for ids in ((3, 4, 5), (6, 7))]
    try:
        phases = [[v.streams.phase_fraction for v in runner.vehicles] for runner in runners]
        assert phases == [[phase_for_sysid(3)] * 3, [phase_for_sysid(6)] * 2]
    finally:
        for runner in runners:
            runner.close()


def test_a_process_given_its_stream_phase_sends_every_aircraft_at_it():
    import time

    from sim_bridge.sitl.clock import SimClock
    from sim_bridge.sitl.config import VehicleConfig
    from sim_bridge.sitl.runner import SitlRunner

    runner = SitlRunner([VehicleConfig(sysid=sysid, endpoint="tcpin:127.0.0.1:0") for sysid in (3, 4)],
                        SimClock(speedup=1.0, epoch_unix_s=time.time()), truth_rate_hz=0, stream_phase=0.25)
    try:
        assert [v.streams.phase_fraction for v in runner.vehicles] == [0.25, 0.25]
    finally:
        runner.close()


@pytest.mark.parametrize("text", ["1.0", "-0.1", "half"])
def test_the_sitl_refuses_a_stream_phase_outside_the_period(text, capsys):
    from sim_bridge.sitl.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--stream-phase", text])
    assert "--stream-phase" in capsys.readouterr().err


def test_telemetry_is_stamped_with_the_time_of_the_state_it_reports():
    import time

    from sim_bridge.sitl.clock import SimClock
    from sim_bridge.sitl.config import VehicleConfig
    from sim_bridge.sitl.runner import SitlRunner

    clock = SimClock(speedup=1.0, epoch_unix_s=time.time() - 5.0)
    runner = SitlRunner([VehicleConfig(sysid=1, endpoint="tcpin:127.0.0.1:0")], clock, truth_rate_hz=0)
    vehicle = runner.vehicles[0]
    stamped = []
    vehicle.send_message_by_id = lambda msg_id, nav=None: stamped.append((nav.boot_ms, vehicle.state.t_s))
    try:
        vehicle.streams.set_interval(GPI, 0.05, clock.sim_s)
        for _ in range(20):
            runner._step()
        assert stamped
        for boot_ms, state_time_s in stamped:  # the step integrates to its end before sending
            assert boot_ms == round(state_time_s * 1000.0)
        assert vehicle.truth().sim_time_s == pytest.approx(vehicle.state.t_s, abs=1e-9)
    finally:
        runner.close()


def test_boot_time_wraps_at_32_bits_as_the_firmwares_millis_does():
    from sim_bridge.sitl.clock import SimClock

    clock = SimClock(epoch_unix_s=0.0)
    wrap_s = 2**32 / 1000.0  # 49.7 days
    assert clock.boot_ms(wrap_s - 0.001) == 2**32 - 1
    assert clock.boot_ms(wrap_s) == 0
    assert clock.boot_ms(wrap_s + 5.0) == 5000
    assert clock.unix_time_s(wrap_s + 5.0) == wrap_s + 5.0  # UTC goes on


def test_every_time_boot_ms_field_encodes_after_the_wrap():
    from sim_bridge.sitl.clock import SimClock

    mav = mavlink.MAVLink(None)
    boot_ms = SimClock(epoch_unix_s=0.0).boot_ms(2**32 / 1000.0 + 60.0)
    for message in (mav.global_position_int_encode(boot_ms, 0, 0, 0, 0, 0, 0, 0, 0),
                    mav.system_time_encode(int(1e15), boot_ms), mav.attitude_encode(boot_ms, 0, 0, 0, 0, 0, 0)):
        assert message.pack(mav)  # a value over 2^32 - 1 would not pack


def test_ground_truth_reports_the_position_and_ground_velocity_the_telemetry_reports():
    import time

    from sim_bridge.sitl.clock import SimClock
    from sim_bridge.sitl.config import VehicleConfig
    from sim_bridge.sitl.runner import SitlRunner
    from swarm_agent.core.frames import GeoOrigin

    clock = SimClock(speedup=1.0, epoch_unix_s=time.time() - 5.0)
    config = VehicleConfig(sysid=1, endpoint="tcpin:127.0.0.1:0", swarm_origin=GeoOrigin(-35.36, 149.16, 580.0),
                           start_east_m=420.0, start_north_m=-130.0, start_heading_deg=70.0,
                           wind_speed_m_s=6.0, wind_from_deg=300.0, wind_turbulence_m_s=1.5)
    runner = SitlRunner([config], clock, truth_rate_hz=0)
    vehicle = runner.vehicles[0]
    try:
        for _ in range(30):
            runner._step()
            truth, nav = vehicle.truth(), vehicle.nav()
            assert (truth.lat_deg, truth.lon_deg) == (nav.lat_deg, nav.lon_deg)
            assert (truth.vel_east_m_s, truth.vel_north_m_s) == (nav.vel_east_m_s, nav.vel_north_m_s)
            assert truth.groundspeed_m_s == nav.groundspeed_m_s
    finally:
        runner.close()
