"""The pure flight model and the truth encoding."""

from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.sitl import model
from sim_bridge.sitl.truth import TRUTH_SIZE, TruthState, truth_header_error, truth_records

G = 9.80665


def fly(state, params, seconds):
    for _ in range(int(round(seconds * model.PHYSICS_RATE_HZ))):
        state = model.step(state, params)
    return state


def test_straight_flight_north_moves_north_at_airspeed():
    s = fly(model.AircraftState(heading_rad=0.0, airspeed_m_s=20.0), model.ModelParams(), 10.0)
    assert math.isclose(s.north_m, 200.0, rel_tol=1e-9) and abs(s.east_m) < 1e-9


@pytest.mark.parametrize("efficiency", [1.0, 0.72])
def test_positive_bank_turns_clockwise_at_the_turn_efficiency_of_the_coordinated_rate(efficiency):
    p = model.ModelParams(roll_tc_s=0.0, roll_delay_s=0.0, turn_efficiency=efficiency)
    s = model.AircraftState(heading_rad=0.0, guidance=model.BankHold(math.radians(30)))
    s = fly(s, p, 1.0)
    rate = efficiency * G * math.tan(math.radians(30)) / 20.0
    assert math.isclose(s.heading_rad, rate * 1.0, rel_tol=1e-6)
    assert s.east_m > 0  # turning right from north goes east


def test_the_bank_starts_to_follow_its_command_after_the_dead_time():
    p = model.ModelParams(roll_tc_s=0.0, roll_delay_s=0.3)
    s = fly(model.AircraftState(guidance=model.BankHold(0.4)), p, 0.29)
    assert s.bank_rad == 0.0
    s = fly(s, p, 0.02)
    assert s.bank_rad == pytest.approx(0.4)


def test_bank_follows_first_order_lag():
    p = model.ModelParams(roll_tc_s=0.5, roll_delay_s=0.0)
    s = fly(model.AircraftState(guidance=model.BankHold(0.4)), p, 0.5)
    assert math.isclose(s.bank_rad, 0.4 * (1 - math.exp(-1)), rel_tol=1e-3)


def test_bank_never_exceeds_roll_limit():
    p = model.ModelParams(roll_limit_rad=math.radians(30), roll_tc_s=0.0, roll_delay_s=0.0)
    s = fly(model.AircraftState(guidance=model.BankHold(math.radians(80))), p, 2.0)
    assert math.isclose(s.bank_rad, math.radians(30))


def test_heading_hold_limits_bank_by_lateral_acceleration():
    p = model.ModelParams(roll_tc_s=0.0, roll_delay_s=0.0)
    s = model.AircraftState(guidance=model.HeadingHold(math.radians(180), 3.0))
    s = model.step(s, p)
    assert math.isclose(abs(s.bank_rad), math.atan(3.0 / G))


def test_heading_hold_settles_without_overshoot():
    p = model.ModelParams(roll_tc_s=0.5, roll_delay_s=0.0)
    s = model.AircraftState(guidance=model.HeadingHold(math.radians(90), 5.0))
    peak = 0.0
    for _ in range(60 * model.PHYSICS_RATE_HZ):
        s = model.step(s, p)
        peak = max(peak, s.heading_rad)
    assert abs(s.heading_rad - math.radians(90)) < math.radians(0.1)
    assert peak < math.radians(90.5)


def test_wind_makes_track_differ_from_heading():
    p = model.ModelParams(wind_east_m_s=5.0)
    s = fly(model.AircraftState(heading_rad=0.0), p, 10.0)
    assert math.isclose(s.east_m, 50.0) and math.isclose(s.north_m, 200.0)
    assert s.heading_rad == 0.0 and s.course_rad(p) > 0.2


def _gusts(std_m_s: float, steps: int, seed: int = 1) -> np.ndarray:
    t = model.Turbulence(random.Random(seed))
    return np.array([t.gust_en_m_s(std_m_s, model.PHYSICS_DT_S) for _ in range(steps)])


def test_turbulence_gusts_have_the_asked_standard_deviation_and_no_mean():
    g = _gusts(2.0, 50_000)
    assert np.sqrt((g ** 2).sum(axis=1).mean()) == pytest.approx(2.0, rel=0.05)
    assert np.abs(g.mean(axis=0)).max() < 0.05


def test_turbulence_is_the_same_for_the_same_seed_and_none_without_it():
    assert np.array_equal(_gusts(1.5, 100), _gusts(1.5, 100))
    assert not _gusts(0.0, 100).any()


def test_a_gust_moves_the_aircraft_and_shows_in_its_ground_velocity():
    p = model.ModelParams()
    s = model.step(model.AircraftState(heading_rad=0.0), p, 0.01, (3.0, -1.0))
    assert math.isclose(s.east_m, 0.03) and math.isclose(s.north_m, 0.01 * (20.0 - 1.0))
    assert s.ground_velocity_en(p) == pytest.approx((3.0, 19.0))


def test_orbit_circles_within_radius():
    p = model.ModelParams()
    s = model.AircraftState(guidance=model.Orbit(0.0, 0.0, 80.0))
    s = fly(s, p, 60.0)
    dists = []
    for _ in range(30 * model.PHYSICS_RATE_HZ):
        s = model.step(s, p)
        dists.append(math.hypot(s.east_m, s.north_m))
        assert abs(s.bank_rad) <= p.roll_limit_rad
    assert 70.0 < min(dists) and max(dists) < 90.0
    assert s.yaw_rate_rad_s > 0  # clockwise


def test_altitude_and_speed_move_to_targets_at_bounded_rates():
    p = model.ModelParams(max_climb_m_s=3.0, max_accel_m_s2=1.5)
    s = replace(model.AircraftState(), target_alt_m=130.0, target_airspeed_m_s=26.0)
    s1 = fly(s, p, 2.0)
    assert math.isclose(s1.alt_m, 106.0) and math.isclose(s1.airspeed_m_s, 23.0)
    s2 = fly(s1, p, 20.0)
    assert math.isclose(s2.alt_m, 130.0) and math.isclose(s2.airspeed_m_s, 26.0)


def test_a_climb_rate_asked_beyond_the_aircrafts_is_flown_at_its_maximum():
    """GUIDED_CHANGE_ALTITUDE at 360 m/s climbed at it, until GLOBAL_POSITION_INT's vz (int16
    cm/s) could not carry the speed and the SITL stopped."""
    p = model.ModelParams(max_climb_m_s=3.0)
    s = replace(model.AircraftState(), target_alt_m=1000.0, climb_limit_m_s=360.0)
    assert math.isclose(fly(s, p, 2.0).alt_m, 106.0)


finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(st.integers(1, 255), st.integers(0, 255), st.booleans(), st.lists(finite, min_size=14, max_size=14))
def test_truth_round_trip(sysid, mode, armed, values):
    t = TruthState(sysid, mode, armed, *values)
    d = TruthState.decode(t.encode())
    assert (d.sysid, d.mode, d.armed) == (sysid, mode, armed)
    assert d.sim_time_s == t.sim_time_s and d.east_m == t.east_m and d.lat_deg == t.lat_deg
    for name in [f.name for f in dataclasses.fields(TruthState)][3:]:  # every field, in its place
        assert math.isclose(getattr(d, name), getattr(t, name), rel_tol=1e-6, abs_tol=1e-30), name


@given(st.lists(st.tuples(st.integers(1, 255), st.integers(0, 255), st.booleans(),
                          st.lists(finite, min_size=14, max_size=14)), max_size=20))
def test_a_log_of_truth_encodings_read_as_records_is_each_decoded(samples):
    truths = [TruthState(sysid, mode, armed, *values) for sysid, mode, armed, values in samples]
    records = truth_records(b"".join(t.encode() for t in truths))
    assert len(records) == len(truths)
    for record, truth in zip(records, truths):
        decoded = TruthState.decode(truth.encode())
        assert (record["sysid"], record["mode"], bool(record["flags"] & 1)) == (decoded.sysid, decoded.mode, decoded.armed)
        for name in [f.name for f in dataclasses.fields(TruthState)][3:]:
            assert float(record[name]) == getattr(decoded, name), name


def test_truth_rejects_wrong_version_and_size():
    data = TruthState(1, 15, True, *([0.0] * 14)).encode()
    assert len(data) == TRUTH_SIZE and truth_header_error(data) is None
    for bad, why in ((b"\x02" + data[1:], "version 2"), (data[:-1], "79 bytes"), (b"", "empty")):
        assert why in truth_header_error(bad)
        with pytest.raises(ValueError, match=why):
            TruthState.decode(bad)


def test_an_orbit_is_flown_at_the_loiter_radius_but_never_tighter_than_the_roll_limit_allows():
    tightest = 12.0**2 / (0.72 * 9.80665)  # 45 deg at 12 m/s, at 0.72 of the coordinated turn rate
    assert model.orbit_radius_m(-80.0, 12.0, math.radians(45), 0.72) == 80.0
    assert model.orbit_radius_m(2.0, 12.0, math.radians(45), 0.72) == pytest.approx(1.1 * tightest)
