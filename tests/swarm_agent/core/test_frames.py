"""Frame conversions: signs of east/north/heading/turns, accuracy, round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core import frames
from swarm_agent.core.frames import GeoOrigin

ORIGIN = GeoOrigin(47.3977, 8.5456, 488.0)
angles = st.floats(-20.0, 20.0, allow_nan=False)


def _ecef(lat_deg, lon_deg, alt_m):
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    return np.array([(n + alt_m) * math.cos(lat) * math.cos(lon), (n + alt_m) * math.cos(lat) * math.sin(lon),
                     (n * (1 - e2) + alt_m) * math.sin(lat)])


def _enu_by_hand(lat_deg, lon_deg, alt_m, o: GeoOrigin):
    d = _ecef(lat_deg, lon_deg, alt_m) - _ecef(o.lat_deg, o.lon_deg, o.alt_m)
    lat, lon = math.radians(o.lat_deg), math.radians(o.lon_deg)
    east = -math.sin(lon) * d[0] + math.cos(lon) * d[1]
    north = -math.sin(lat) * math.cos(lon) * d[0] - math.sin(lat) * math.sin(lon) * d[1] + math.cos(lat) * d[2]
    up = math.cos(lat) * math.cos(lon) * d[0] + math.cos(lat) * math.sin(lon) * d[1] + math.sin(lat) * d[2]
    return east, north, up


def test_point_north_of_origin_has_positive_north():
    e, n, _ = frames.geodetic_to_enu(ORIGIN.lat_deg + 0.001, ORIGIN.lon_deg, ORIGIN.alt_m, ORIGIN)
    assert n > 100 and abs(e) < 1e-6


def test_point_east_of_origin_has_positive_east():
    e, n, _ = frames.geodetic_to_enu(ORIGIN.lat_deg, ORIGIN.lon_deg + 0.001, ORIGIN.alt_m, ORIGIN)
    assert e > 50 and abs(n) < 0.01


def test_enu_matches_independent_ecef_method_within_10cm_over_10km():
    for de, dn in ((10000, 0), (0, 10000), (-7071, 7071), (5000, -8000)):
        lat, lon, alt = frames.enu_to_geodetic(de, dn, 50.0, ORIGIN)
        e, n, u = _enu_by_hand(lat, lon, alt, ORIGIN)
        assert math.dist((e, n, u), (de, dn, 50.0)) < 0.1


@given(st.floats(-10000, 10000), st.floats(-10000, 10000), st.floats(-100, 1000))
def test_geodetic_enu_round_trip(east, north, up):
    lat, lon, alt = frames.enu_to_geodetic(east, north, up, ORIGIN)
    e, n, u = frames.geodetic_to_enu(lat, lon, alt, ORIGIN)
    assert math.dist((e, n, u), (east, north, up)) < 1e-3


@given(st.floats(-85, 85), st.floats(-180, 180), st.floats(-400, 5000),
       st.floats(-200_000, 200_000), st.floats(-200_000, 200_000), st.floats(-400, 5000))
def test_the_point_at_an_altitude_over_an_east_and_north_lies_at_that_east_and_north(
        lat0, lon0, alt0, east, north, alt):
    origin = GeoOrigin(lat0, lon0, alt0)
    lat, lon = frames.horizontal_to_geodetic(east, north, alt, origin)
    e, n, _ = frames.geodetic_to_enu(lat, lon, alt, origin)
    assert math.hypot(e - east, n - north) < 1e-6


@given(st.floats(-85, 85), st.floats(-180, 180), st.floats(-400, 5000),
       st.floats(-50000, 50000), st.floats(-50000, 50000), st.floats(-500, 20000))
def test_conversions_agree_with_pymap3d_to_a_micrometre(lat0, lon0, alt0, east, north, up):
    pymap3d = pytest.importorskip("pymap3d")
    origin = GeoOrigin(lat0, lon0, alt0)
    lat, lon, alt = frames.enu_to_geodetic(east, north, up, origin)
    ref = pymap3d.enu2geodetic(east, north, up, lat0, lon0, alt0)
    assert math.dist(_ecef(lat, lon, alt), _ecef(*ref)) < 1e-6
    e, n, u = frames.geodetic_to_enu(*ref, origin)
    assert math.dist((e, n, u), pymap3d.geodetic2enu(*ref, lat0, lon0, alt0)) < 1e-6


def test_conversions_take_arrays_elementwise():
    east, north = np.array([0.0, 1500.0, -30000.0]), np.array([0.0, -700.0, 12000.0])
    lat, lon, alt = frames.enu_to_geodetic(east, north, np.zeros(3), ORIGIN)
    for k in range(3):
        one = frames.enu_to_geodetic(float(east[k]), float(north[k]), 0.0, ORIGIN)
        assert np.allclose((lat[k], lon[k], alt[k]), one, rtol=0, atol=1e-9)


def test_flying_east_is_psi_90_and_phi_0():
    assert frames.heading_cw_from_north_to_phi(math.radians(90)) == 0.0
    assert frames.phi_to_heading_cw_from_north(0.0) == math.radians(90)
    ve, vn = frames.velocity_en_from_heading(math.radians(90), 20.0)
    assert ve == 20.0 and abs(vn) < 1e-12


def test_flying_north_is_psi_0_and_phi_half_pi():
    assert math.isclose(frames.heading_cw_from_north_to_phi(0.0), math.pi / 2)
    assert frames.phi_to_heading_cw_from_north(math.pi / 2) == 0.0
    assert frames.course_cw_from_north(0.0, 5.0) == 0.0


def test_flying_west_and_south():
    assert math.isclose(frames.heading_cw_from_north_to_phi(math.radians(270)), math.pi)
    assert math.isclose(frames.phi_to_heading_cw_from_north(-math.pi / 2), math.pi)
    assert math.isclose(frames.course_cw_from_north(-3.0, 0.0), math.radians(270))


def test_right_turn_has_positive_yaw_rate_and_negative_turn_rate():
    bank = math.radians(30)  # right wing down
    psi_dot = frames.yaw_rate_for_bank(bank, 20.0)
    omega = frames.turn_rate_for_bank(bank, 20.0)
    assert psi_dot > 0 and omega < 0
    assert math.isclose(omega, frames.yaw_rate_to_turn_rate(psi_dot))
    assert math.isclose(psi_dot, 9.80665 * math.tan(bank) / 20.0)


def test_bank_for_counter_clockwise_turn_is_negative():
    assert frames.bank_for_turn_rate(0.2, 20.0) < 0  # omega > 0: left turn, left wing down


def test_bank_for_turn_rate_formula():
    assert math.isclose(frames.bank_for_turn_rate(-0.3, 25.0), math.atan(0.3 * 25.0 / 9.80665))


@given(st.floats(-1.5, 1.5), st.floats(5.0, 60.0), st.floats(0.3, 1.2))
def test_bank_turn_rate_round_trip(bank, airspeed, efficiency):
    omega = frames.turn_rate_for_bank(bank, airspeed, efficiency)
    assert math.isclose(frames.bank_for_turn_rate(omega, airspeed, efficiency), bank, abs_tol=1e-9)


@given(st.floats(0.01, 1.4), st.floats(5.0, 60.0), st.floats(0.3, 1.2))
def test_a_less_efficient_airframe_turns_slower_at_a_bank_and_needs_more_bank_for_a_turn(bank, airspeed, efficiency):
    assert math.isclose(frames.yaw_rate_for_bank(bank, airspeed, efficiency),
                        efficiency * frames.yaw_rate_for_bank(bank, airspeed), rel_tol=1e-12)
    assert math.isclose(frames.turn_radius_for_bank(bank, airspeed, efficiency),
                        frames.turn_radius_for_bank(bank, airspeed) / efficiency, rel_tol=1e-9)


@given(angles)
def test_heading_phi_round_trip(psi):
    back = frames.phi_to_heading_cw_from_north(frames.heading_cw_from_north_to_phi(psi))
    assert abs(frames.wrap_pi(back - psi)) < 1e-9
    assert 0.0 <= back < 2 * math.pi


@given(angles)
def test_yaw_rate_turn_rate_round_trip(rate):
    assert frames.turn_rate_to_yaw_rate(frames.yaw_rate_to_turn_rate(rate)) == rate


@given(angles)
def test_wrap_pi_range_and_equivalence(a):
    w = frames.wrap_pi(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrapping_a_number_equals_wrapping_it_as_an_array(a):
    assert frames.wrap_pi(a) == float(frames.wrap_pi(np.array([a]))[0])
    assert frames.wrap_2pi(a) == float(frames.wrap_2pi(np.array([a]))[0])
    assert 0.0 <= frames.wrap_2pi(a) < 2 * math.pi


def test_wrap_2pi_of_a_tiny_negative_angle_is_below_two_pi():
    assert frames.wrap_2pi(-1e-300) < 2 * math.pi
    assert frames.wrap_2pi(-1e-17) < 2 * math.pi


def test_wrap_pi_maps_minus_pi_to_pi():
    assert float(frames.wrap_pi(-math.pi)) == pytest.approx(math.pi)
    assert float(frames.wrap_pi(3 * math.pi)) == pytest.approx(math.pi)


def test_functions_accept_arrays():
    psi = np.radians([0.0, 90.0, 180.0, 270.0])
    np.testing.assert_allclose(frames.heading_cw_from_north_to_phi(psi), [math.pi / 2, 0.0, -math.pi / 2, math.pi])


def test_turn_limit_from_bank_limit():
    omega_max = frames.max_turn_rate_for_bank_limit(math.radians(45), 20.0)
    assert math.isclose(omega_max, 9.80665 / 20.0)
    assert math.isclose(frames.turn_radius_for_bank(math.radians(45), 20.0), 400 / 9.80665)


@given(st.floats(1.0, 60.0), st.floats(1.0, 60.0))
def test_stall_prevention_keeps_the_load_factor_within_the_lift_to_spare(airspeed, airspeed_min):
    bank = frames.stall_prevention_bank_limit_rad(airspeed, airspeed_min)
    if airspeed <= airspeed_min:
        assert bank == 0.0
    else:
        assert 0.0 < bank < math.pi / 2
        assert 1.0 / math.cos(bank) == pytest.approx((airspeed / airspeed_min) ** 2, rel=1e-9)


@given(st.floats(10.0, 30.0), st.floats(0.0, 0.6), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi),
       st.floats(-0.9, 0.9))
def test_the_bank_for_a_course_rate_in_wind_turns_the_ground_track_at_that_rate(
        airspeed, wind_fraction, wind_to, air_course, bank):
    """Fly the air velocity round at the coordinated rate of ``bank`` for a short step in a steady
    wind: the ground track turns at the rate whose bank is ``bank``."""
    wind = (wind_fraction * airspeed * math.cos(wind_to), wind_fraction * airspeed * math.sin(wind_to))
    omega_air = frames.turn_rate_for_bank(bank, airspeed)
    dt = 1e-4

    def ground(theta):
        return airspeed * math.cos(theta) + wind[0], airspeed * math.sin(theta) + wind[1]

    g0, g1 = ground(air_course), ground(air_course + omega_air * dt)
    course_rate = math.remainder(math.atan2(g1[1], g1[0]) - math.atan2(g0[1], g0[0]), 2 * math.pi) / dt
    assert frames.bank_for_course_rate(course_rate, g0, wind) == pytest.approx(bank, abs=1e-3)


def test_without_wind_the_bank_for_a_course_rate_is_the_coordinated_turns_at_the_ground_speed():
    ground = (12.0 * math.cos(0.7), 12.0 * math.sin(0.7))
    assert frames.bank_for_course_rate(0.2, ground, (0.0, 0.0), 0.72) == pytest.approx(
        float(frames.bank_for_turn_rate(0.2, 12.0, 0.72)))
