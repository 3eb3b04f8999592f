"""Traffic on our SITL's ADS-B list (``sim_bridge/sitl/adsb.py``), in process and as a real SITL
process read by a pymavlink client: what ArduPlane sends for its ADS-B receiver's traffic."""

from __future__ import annotations

import math

import pytest

from sim_bridge.sitl.adsb import AdsbList, write_traffic_file
from sim_bridge.sitl.transport import mavlink
from swarm_agent.config.scenario import IntruderSpec
from swarm_agent.core.frames import CMAC
from swarm_agent.core.trajectories import trajectory_from_dict
from swarm_agent.transport.mavlink_codec import traffic_report

NORTHBOUND = {"kind": "line", "start_m": [0.0, -3000.0], "velocity_m_s": [0.0, 30.0]}  # through the origin at t = 100 s


def _traffic(icao: int, start_north_m: float = -3000.0) -> IntruderSpec:
    table = {**NORTHBOUND, "start_m": [0.0, start_north_m]}
    return IntruderSpec(icao, trajectory_from_dict(table), 100.0, 1, table)


def _sent(adsb: AdsbList, until_s: float, own=(0.0, 0.0), step_s: float = 0.02):
    enc = mavlink.MAVLink(None, 1, 1)
    out = []
    for k in range(round(until_s / step_s)):
        t = k * step_s
        out += [(t, enc.decode(bytearray(m.pack(enc)))) for m in adsb.messages(enc, t, own)]
    return out


def test_each_vehicle_goes_out_once_a_second_with_what_was_heard_of_it_then():
    sent = _sent(AdsbList([_traffic(1), _traffic(2, -2000.0)], CMAC), 10.0)
    per_vehicle = {icao: [t for t, m in sent if m.ICAO_address == icao] for icao in (1, 2)}
    assert all(len(times) == 10 for times in per_vehicle.values())
    assert all(b - a == pytest.approx(1.0, abs=0.21) for times in per_vehicle.values() for a, b in zip(times, times[1:]))
    t, first = sent[0]
    report = traffic_report(first, CMAC, received_s=t + first.tslc)
    assert report.position_m == pytest.approx((0.0, -3000.0), abs=0.05)  # heard at t = 0
    assert report.velocity_en_m_s == pytest.approx((0.0, 30.0), abs=0.01)
    assert report.altitude_m == pytest.approx(CMAC.alt_m + 100.0)
    assert first.flags == 0x1FF and first.altitude_type == mavlink.ADSB_ALTITUDE_TYPE_PRESSURE_QNH


def test_a_full_list_goes_out_at_the_stream_rate_each_vehicle_less_often():
    sent = _sent(AdsbList([_traffic(i, -3000.0 + i) for i in range(1, 11)], CMAC), 20.0)
    assert len(sent) == pytest.approx(5 * 20, abs=2)  # 5 Hz, one vehicle a message
    for icao in range(1, 11):
        times = [t for t, m in sent if m.ICAO_address == icao]
        assert all(b - a == pytest.approx(2.0, abs=0.01) for a, b in zip(times, times[1:]))  # ten at 5 Hz


def test_traffic_beyond_the_list_radius_is_not_sent():
    sent = _sent(AdsbList([_traffic(1, -30_000.0)], CMAC), 3.0)
    assert sent == []


def test_the_scenario_s_intruders_reach_a_sitl_process_and_its_client_reads_them(tmp_path, sitl_factory):
    traffic = tmp_path / "traffic.json"
    write_traffic_file(traffic, [IntruderSpec(0xA1B2C3, trajectory_from_dict(NORTHBOUND), 100.0, 14, NORTHBOUND)])
    client = sitl_factory("--speedup", "10", "--sysid", "1", "--traffic", str(traffic)).connect()
    sitl_factory.clients.append(client)
    adsb = client.recv_type("ADSB_VEHICLE", sim_timeout_s=5.0)
    now = client.sim_s
    report = traffic_report(adsb, CMAC, received_s=now)
    assert report.icao_address == 0xA1B2C3 and report.emitter_type == 14
    heard_s = now - adsb.tslc  # the receiver heard it up to a second before the list sent it
    assert report.position_m[0] == pytest.approx(0.0, abs=0.05)
    assert report.position_m[1] == pytest.approx(-3000.0 + 30.0 * heard_s, abs=30.0 * 1.3)
    assert math.hypot(*report.velocity_en_m_s) == pytest.approx(30.0, abs=0.01)
