"""Swarm runs on the real ArduPlane SITL firmware: one firmware process per aircraft, from the
ground to the encounter, with ground truth from its SIM_STATE."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.fleet import FirmwareVersion, aircraft_options
from sim_bridge.firmware.truth import TruthStamper, truth_from_sim_state
from sim_bridge.swarm.options import SitlSettings
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.frames import GeoOrigin, enu_to_geodetic, geodetic_to_enu
from tests.conftest import CONFIG, ROOT
from tests.firmware import firmware_binary

ORIGIN = GeoOrigin(51.5, -0.1, 50.0)


def sim_state(lat_deg, lon_deg, alt_m=110.0, vn=0.0, ve=22.0, roll=0.0, pitch=0.0, yaw=math.pi / 2, q=0.0, r=0.0):
    m = mavlink.MAVLink_sim_state_message(1, 0, 0, 0, roll, pitch, yaw, 0, 0, -9.8, 0.0, q, r, float(lat_deg),
                                          float(lon_deg), alt_m, 0, 0, vn, ve, 0.0, round(lat_deg * 1e7),
                                          round(lon_deg * 1e7))
    return m


def test_a_sim_state_is_placed_in_the_swarm_frame_with_its_course():
    lat, lon, _ = enu_to_geodetic(300.0, -120.0, 0.0, ORIGIN)
    truth = truth_from_sim_state(sim_state(float(lat), float(lon), vn=-22.0, ve=0.0, yaw=math.pi),
                                 sysid=4, mode=15, armed=True, sim_time_s=12.5, origin=ORIGIN, airspeed_m_s=22.0)
    assert (truth.east_m, truth.north_m) == pytest.approx((300.0, -120.0), abs=0.02)
    assert truth.phi_ccw_from_east_rad == pytest.approx(-math.pi / 2)  # flying south
    assert truth.groundspeed_m_s == pytest.approx(22.0)
    assert (truth.sysid, truth.mode, truth.sim_time_s) == (4, 15, 12.5)


def test_the_truths_yaw_rate_is_the_euler_rate_of_the_simulators_body_rates():
    bank = math.radians(30)
    truth = truth_from_sim_state(sim_state(51.5, -0.1, roll=bank, q=0.1, r=0.2), sysid=1, mode=15, armed=True,
                                 sim_time_s=0.0, origin=ORIGIN, airspeed_m_s=22.0)
    assert truth.yaw_rate_rad_s == pytest.approx(0.1 * math.sin(bank) + 0.2 * math.cos(bank))


def test_truth_waits_for_utc_and_is_stamped_on_the_swarm_time_base():
    stamper = TruthStamper(1, ORIGIN, epoch_unix_s=1_800_000_100.0)
    state = sim_state(51.5, -0.1)
    state._header.srcSystem = 1
    attitude = mavlink.MAVLink_attitude_message(40_000, 0, 0, 0, 0, 0, 0)
    attitude._header.srcSystem = 1
    assert stamper.on_message(attitude) is None
    assert stamper.on_message(state) is None  # no UTC yet
    no_utc = mavlink.MAVLink_system_time_message(0, 39_900)
    no_utc._header.srcSystem = 1
    stamper.on_message(no_utc)
    assert stamper.on_message(state) is None
    utc = mavlink.MAVLink_system_time_message(int((1_800_000_000 + 39.9) * 1e6), 39_900)
    utc._header.srcSystem = 1
    stamper.on_message(utc)
    assert stamper.on_message(state).sim_time_s == pytest.approx(40.0 - 100.0)


def test_the_version_is_read_from_autopilot_version():
    m = mavlink.MAVLink_autopilot_version_message(0, (4 << 24) | (6 << 16) | (3 << 8) | 255, 0, 0, 0,
                                                  list(b"3fc7011a"), [0] * 8, [0] * 8, 0, 0, 0)
    assert FirmwareVersion.from_message(m) == FirmwareVersion("4.6.3", "official", "3fc7011a")


def test_each_aircraft_takes_off_from_its_initial_position_facing_its_initial_heading():
    scenario = load_scenario(CONFIG / "arduplane_headon2.toml")
    options = aircraft_options(scenario, 2, Path("/opt/ap/arduplane"), 7, speedup=5.0, start_time_unix_s=1_800_000_000)
    east, north, _ = geodetic_to_enu(options.home.lat_deg, options.home.lon_deg, options.home.alt_m, scenario.origin)
    assert (float(east), float(north)) == pytest.approx(scenario.vehicle(2).initial_position_m, abs=0.01)
    assert options.home.heading_deg == pytest.approx(270.0)  # phi = pi: west
    assert options.sysid == 2 and options.instance == 7 and options.companion_port == 5762 + 70
    assert "--start-time" in options.command() and "-P" not in options.command()


def test_an_unknown_autopilot_is_refused_by_name():
    (violation,) = SitlSettings(autopilot="px4").check()
    assert violation.rule == "autopilot" and "sitl.autopilot" in violation.message


@pytest.mark.slow
def test_the_firmware_autopilot_without_a_binary_is_a_config_error(tmp_path, monkeypatch):
    monkeypatch.delenv("ARDUPLANE_SITL", raising=False)
    proc = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "arduplane_headon2.toml"),
                           "--autopilot", "arduplane", "--out", str(tmp_path / "run")],
                          cwd=ROOT, capture_output=True, text=True, timeout=60, env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode == 2, proc.stderr
    assert "--arduplane" in proc.stderr


@pytest.mark.firmware
def test_two_real_arduplanes_fly_the_head_on_encounter_and_keep_separation(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "run", str(CONFIG / "arduplane_headon2.toml"), "--out", str(out),
         "--autopilot", "arduplane", "--arduplane", str(firmware_binary()), "--speedup", "10", "--duration", "250",
         "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["autopilot"]["name"] == "arduplane" and metrics["autopilot"]["version"] == "4.6.3"
    # the launcher is the ground station: its heartbeats keep the GCS failsafe (on, "continue") off
    assert metrics["autopilot"]["parameters"]["FS_GCS_ENABL"] == 1 and metrics["autopilot"]["parameters"]["FS_LONG_ACTN"] == 0
    said = [t for texts in metrics["autopilot"]["statustexts"].values() for t in texts]
    assert not [t for t in said if "Failsafe" in t], said
    assert metrics["separation_violations"] == 0 and metrics["aux_violations"] == 0
    assert metrics["conflicts"], "the auxiliaries met inside h_alpha: an encounter was flown"
    for vid in (1, 2):
        stats = json.loads((out / "logs" / f"agent-{vid}.json").read_text())
        assert stats["phase"] == "ENGAGED"
        assert (out / "logs" / f"arduplane-{vid}.log").stat().st_size > 0


def test_check_refuses_a_speed_outside_the_firmwares_airspeed_range_naming_its_parameters():
    proc = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "check", str(CONFIG / "arduplane_headon2.toml"),
                           "--set", "sitl.autopilot=arduplane", "--set", "vehicle_types.plane.speed_m_s=35"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "[autopilot_airspeed]" in proc.stderr and "AIRSPEED_MAX = 30" in proc.stderr
