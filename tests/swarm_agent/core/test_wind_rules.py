"""What the guarantee needs in a steady wind (``swarm_agent/core/wind.py``; the firmware's own wind is
tests/conformance/test_wind.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from swarm_agent.core.design import AircraftLimits, design_vehicle
from swarm_agent.core.frames import max_turn_rate_for_bank_limit
from swarm_agent.core.params import heading_rate_budget
from swarm_agent.core.wind import WIND_RULES, WindWatch, check_wind, tolerated_wind_m_s

BANK = math.radians(55.0)
ETA = 0.72


def _vehicle(wind_m_s: float = 0.0):
    return design_vehicle(AircraftLimits("a", 22.0, 55.0, None, ETA), wind_m_s=wind_m_s)


def test_in_calm_air_no_wind_rule_is_warned():
    assert check_wind("vehicles[id=1]", _vehicle(), 0.0, BANK, ETA) == []


@given(wind=st.floats(0.0, 6.0))
def test_each_tolerated_wind_is_where_its_rule_is_met_with_equality(wind):
    p = _vehicle(wind)
    w = tolerated_wind_m_s(p, BANK, ETA)
    v, vd = p.speed_m_s, p.desired_speed_m_s
    assert p.desired_speed_m_s + p.kappa_o_m_s + p.kappa_alpha_m_s == pytest.approx(v - w["wind_speed_budget"])
    at_heading_limit = p.k_heading_rad_s + 3 * (1 + math.pi) * (v + w["wind_heading_rate"] + vd) / p.r_phi_m
    assert at_heading_limit == pytest.approx(p.turn_rate_limit_rad_s)
    reachable = float(max_turn_rate_for_bank_limit(BANK, v + w["wind_turn_rate"], ETA))
    assert reachable == pytest.approx(p.turn_rate_limit_rad_s)


@given(wind=st.floats(0.1, 6.0))
def test_a_design_for_a_wind_keeps_every_rule_in_that_wind(wind):
    p = _vehicle(wind)
    assert check_wind("a", p, wind, BANK, ETA) == []
    assert min(tolerated_wind_m_s(p, BANK, ETA).values()) >= wind * (1 - 1e-9)


def test_a_calm_design_in_a_30_percent_wind_breaks_each_rule_by_name():
    out = check_wind("vehicles[id=3]", _vehicle(), 6.6, BANK, ETA)
    assert [x.rule for x in out] == list(WIND_RULES)
    assert all(x.severity == "warn" and "vehicles[id=3]" in x.message and "6.6 m/s wind" in x.message for x in out)


@pytest.mark.parametrize("rule", WIND_RULES)
def test_a_rule_is_warned_just_beyond_its_tolerated_wind_and_not_before(rule):
    p = _vehicle(3.0)
    w = tolerated_wind_m_s(p, BANK, ETA)[rule]
    assert w > 0
    assert rule not in {x.rule for x in check_wind("a", p, 0.999 * w, BANK, ETA)}
    assert rule in {x.rule for x in check_wind("a", p, 1.001 * w, BANK, ETA)}


def test_eq18_at_the_fastest_ground_speed_is_the_still_air_budget_with_v_plus_w():
    p = _vehicle()
    w = tolerated_wind_m_s(p, BANK, ETA)["wind_heading_rate"]
    faster = p.__class__(**{**p.__dict__, "speed_m_s": p.speed_m_s + w})
    assert heading_rate_budget(faster) == pytest.approx(p.turn_rate_limit_rad_s)


def test_the_wind_watch_warns_of_a_rule_once_until_the_wind_drops_clearly_below_it():
    watch = WindWatch("a", _vehicle(3.0), BANK, ETA, hysteresis_m_s=0.5)
    edge = watch.tolerated["wind_speed_budget"]

    def budget_warned(wind_m_s: float) -> bool:
        return "wind_speed_budget" in {x.rule for x in watch.observe(wind_m_s)}

    assert not budget_warned(edge - 0.1)
    assert budget_warned(edge + 0.1)
    assert not budget_warned(edge - 0.3) and not budget_warned(edge + 0.1)
    assert not budget_warned(edge - 0.6)
    assert budget_warned(edge + 0.1)


@given(st.lists(st.floats(0.0, 15.0), max_size=40))
def test_the_wind_watch_warns_as_its_full_judgement_does_for_any_sequence_of_winds(winds):
    quick, judged = (WindWatch("a", _vehicle(3.0), BANK, ETA, hysteresis_m_s=0.5) for _ in range(2))
    for wind in winds:
        assert quick.observe(wind) == judged._judge(wind)
        assert quick.broken == judged.broken
