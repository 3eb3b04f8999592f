"""The flight-model calibration: its fits recover known parameters, and flown through our SITL
they find the parameters it was started with."""

import math
import queue
import subprocess
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from sim_bridge.firmware.calibration import first_order_response, fit, fit_first_order_lag, fly_steps, largest_rate
from sim_bridge.firmware.process import GCS_COMPONENT, GCS_SYSTEM
from sim_bridge.sitl import launch
from tests.conftest import ROOT


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(tau=st.floats(0.1, 1.5), delay=st.sampled_from([0.0, 0.1, 0.2, 0.3]))
def test_a_first_order_lag_with_dead_time_is_recovered(tau, delay):
    t = np.arange(0.0, 20.0, 0.04)
    u = np.where(t < 2, 0.0, np.where(t < 8, 0.5, np.where(t < 14, -0.5, 0.8)))
    y = first_order_response(t, u, tau, delay, 0.0)
    found = fit_first_order_lag(t, u, y)
    assert found.tau_s == pytest.approx(tau, abs=0.03)
    assert found.delay_s == pytest.approx(delay, abs=0.021)


def test_the_largest_rate_of_a_ramp_is_its_slope():
    t = np.arange(0.0, 30.0, 0.1)
    y = np.clip(2.5 * (t - 10.0), 0.0, 30.0)
    assert largest_rate(t, y) == pytest.approx(2.5, rel=0.02)


@pytest.mark.slow
def test_flown_through_our_sitl_the_fit_finds_the_parameters_it_was_started_with(tmp_path):
    cmd = launch.command(["--speedup", "10", "--sysid", "1", "--endpoint", launch.FREE_LOOPBACK_ENDPOINT,
                          "--airspeed", "22", "--airspeed-min", "10", "--airspeed-max", "30", "--bank-limit-deg", "65",
                          "--roll-tc", "0.4", "--roll-delay", "0.1", "--turn-efficiency", "0.8", "--armed",
                          "--mode", "GUIDED"])
    with open(tmp_path / "sitl.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x.strip()) for x in proc.stdout], daemon=True).start()
        url = launch.read_ready_lines(lines, proc, 1)[1]
        conn = mavutil.mavlink_connection("tcp:" + url.split(":", 1)[1], source_system=GCS_SYSTEM,
                                          source_component=GCS_COMPONENT, retries=20)
        found = fit(fly_steps(conn, 1, 22.0, 584.0 + 100.0, speed_step_s=15.0, climb_step_s=20.0))
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert found.roll.tau_s == pytest.approx(0.4, abs=0.05)
    assert found.roll.delay_s == pytest.approx(0.1, abs=0.05)
    assert found.turn_rate_ratio == pytest.approx(0.8, abs=0.02)
    assert found.max_accel_m_s2 == pytest.approx(1.5, rel=0.1)
    assert found.max_climb_m_s == pytest.approx(4.3, rel=0.1)
    assert math.isfinite(found.turn_rate_rms_rad_s)
