"""swarm-sim design: aircraft limits in, a parameter set passing every section-5 rule out."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.cli import main
from swarm_agent.core.design import AircraftLimits, DesignError, design_swarm
from swarm_agent.core.params import check_geometry, check_vehicle

aircraft = st.builds(
    lambda name, v, bank, frac: AircraftLimits(name, v, bank, frac * v),
    st.sampled_from(["a"]), st.floats(8.0, 40.0), st.floats(20.0, 60.0), st.floats(0.3, 0.9),
)


@settings(max_examples=100)
@given(st.lists(aircraft, min_size=1, max_size=3), st.floats(5.0, 100.0))
def test_design_passes_every_rule_including_eq18(fleet, safe_distance):
    fleet = [AircraftLimits(f"type{k}", a.speed_m_s, a.bank_limit_deg, a.desired_speed_m_s) for k, a in enumerate(fleet)]
    design = design_swarm(fleet, safe_distance_m=safe_distance)
    max_r_b = max(p.r_b_m for p in design.vehicle_types.values())
    problems = check_geometry(design.geometry, max_r_b)
    for name, p in design.vehicle_types.items():
        problems += check_vehicle(name, p, p.desired_speed_m_s)
    assert problems == []


def test_turn_rate_limit_is_the_coordinated_turn_at_the_bank_limit():
    a = AircraftLimits("x", 20.0, 45.0)
    assert a.turn_rate_limit_rad_s == pytest.approx(9.80665 / 20.0)


def test_the_turn_rate_limit_scales_with_the_airframes_turn_efficiency():
    a = AircraftLimits.parse("plane:speed=22,bank=55,efficiency=0.72")
    assert a.turn_rate_limit_rad_s == pytest.approx(0.72 * 9.80665 * math.tan(math.radians(55)) / 22.0)
    with pytest.raises(DesignError, match="turn efficiency"):
        AircraftLimits.parse("plane:speed=22,bank=55,efficiency=0")


def test_too_short_a_range_names_the_limiting_aircraft():
    with pytest.raises(DesignError, match="'large'.*25") as info:
        design_swarm([AircraftLimits("small", 18, 45), AircraftLimits("large", 25, 45)], safe_distance_m=30, comm_range_m=2000)
    assert "R = 2000" in str(info.value)


def test_desired_speed_not_below_airspeed_is_impossible():
    with pytest.raises(DesignError, match="desired speed"):
        design_swarm([AircraftLimits("x", 20, 45, 20)], safe_distance_m=30)


def test_spec_parsing_rejects_unknown_keys():
    with pytest.raises(DesignError, match="speed= and bank="):
        AircraftLimits.parse("x:speed=20,roll=45")


def test_design_cli_writes_toml_that_a_scenario_can_use(tmp_path, capsys):
    out = tmp_path / "types.toml"
    code = main(["design", "--aircraft", "small:speed=18,bank=45", "--safe-distance", "30", "--toml", str(out)])
    assert code == 0
    text = out.read_text()
    assert "[vehicle_types.small]" in text and "[swarm]" in text
    assert "eq. 18" in capsys.readouterr().out


def test_design_cli_exits_2_naming_the_impossible_limit(capsys):
    code = main(["design", "--aircraft", "big:speed=25,bank=45", "--safe-distance", "30", "--range", "500"])
    assert code == 2
    assert "too short" in capsys.readouterr().err


def test_higher_bank_limit_gives_smaller_radii():
    r45 = design_swarm([AircraftLimits("x", 20, 45)], safe_distance_m=30).vehicle_types["x"].r_b_m
    r60 = design_swarm([AircraftLimits("x", 20, 60)], safe_distance_m=30).vehicle_types["x"].r_b_m
    assert r60 < r45 * math.tan(math.radians(45)) / math.tan(math.radians(60)) * 1.01


def test_a_design_for_a_wind_is_refused_when_the_slowest_ground_speed_is_not_above_v_d():
    with pytest.raises(DesignError, match="v - w = 15.4 m/s, not above v_d = 17.6"):
        design_swarm([AircraftLimits("plane", 22.0, 55.0, 17.6, 0.72)], safe_distance_m=50.0, wind_m_s=6.6)


def test_a_design_for_a_wind_reports_the_wind_rules_kept():
    design = design_swarm([AircraftLimits("plane", 22.0, 55.0, 11.0, 0.72)], safe_distance_m=50.0, wind_m_s=6.6)
    rows = [r for r in design.margins() if r[0].startswith("wind")]
    assert len(rows) == 3 and all(value <= limit + 1e-9 for _, _, value, limit in rows)
    assert "steady wind of 6.6 m/s" in design.report() and "steady wind of 6.6 m/s" in design.to_toml()


def test_design_reports_the_margins_of_an_agent_at_its_rate(capsys):
    assert main(["design", "--aircraft", "plane:speed=22,bank=55,desired=11,efficiency=0.72", "--safe-distance", "50",
                 "--control-rate", "20"]) == 0
    out = capsys.readouterr().out
    assert all(term in out for term in ("control_period", "turn_response", "aux_step", "peer_age"))
    # (22 + 20.9) m/s x 0.58 s
    assert "turn_response      24.8820 m" in out


@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 30.0), st.floats(10.0, 60.0), st.floats(0.02, 0.2), st.floats(0.0, 1.0), st.floats(0.0, 1.0),
       st.sampled_from(["eq15", "standoff"]))
def test_designed_for_the_margins_of_a_late_loop_a_vehicle_has_a_bound_and_a_band(v, bank, period, turn, age, law):
    from swarm_agent.core.margins import Conditions, check_margins, margins
    from swarm_agent.core.params import ControlGains
    c = Conditions(period, turn, 0.0, age)
    design = design_swarm([AircraftLimits("a", v, bank)], safe_distance_m=10.0, margin_conditions=c, heading_law=law)
    m = margins(design.geometry, ControlGains.of(list(design.vehicle_types.values())), c, law)
    assert check_margins(m) == []  # k (T + tau + d) <= 1/e, e_h < e*, and the band is open
    g = m.geometry
    assert g.R_alpha_m - g.r_alpha_m >= 0.2 * g.r_alpha_m - 1e-6


def test_design_with_margins_chooses_the_range_the_inflated_band_needs(capsys):
    assert main(["design", "--aircraft", "bot:speed=2,bank=15", "--safe-distance", "10", "--control-rate", "20",
                 "--turn-response", "0.6", "--peer-age", "0.65"]) == 0
    out = capsys.readouterr().out
    assert "heading_recovery" in out and "R = 424.0 m" in out and "r_phi = r_B = 52.0 m" in out
    assert main(["design", "--aircraft", "bot:speed=2,bank=15", "--safe-distance", "10", "--range", "250",
                 "--control-rate", "20", "--turn-response", "0.6", "--peer-age", "0.65"]) == 2
    assert "margin_room" in capsys.readouterr().err


@settings(max_examples=100)
@given(st.lists(aircraft, min_size=1, max_size=3), st.floats(5.0, 100.0))
def test_a_design_for_the_standoff_law_passes_its_budget(fleet, safe_distance):
    fleet = [AircraftLimits(f"type{k}", a.speed_m_s, a.bank_limit_deg, a.desired_speed_m_s) for k, a in enumerate(fleet)]
    design = design_swarm(fleet, safe_distance_m=safe_distance, heading_law="standoff")
    assert [x for n, p in design.vehicle_types.items() for x in check_vehicle(n, p, p.desired_speed_m_s, "standoff")] == []
    assert "k + 6(v+v_a)/r_phi" in design.report()


def test_under_the_standoff_law_the_margins_ask_within_a_fifth_of_eq_18s_range(capsys):
    """The vehicle of docs/controller.md section 10: eq. 18 alone asks R > r + 4 r_B = 182 m; with the
    margins of a 20 Hz loop, a 0.6 s turn response and 0.65 s old peers eq. 15 asks 424 m, the standoff law 141 m."""
    from swarm_agent.core.margins import Conditions, margins, needed_range_m
    from swarm_agent.core.params import ControlGains
    bot = [AircraftLimits("bot", 2.0, 15.0)]
    alone = design_swarm(bot, safe_distance_m=10.0).vehicle_types["bot"]
    assert 10.0 + 4 * alone.r_b_m == pytest.approx(182.0)
    c = Conditions(0.05, 0.6, 0.0, 0.65)
    design = design_swarm(bot, safe_distance_m=10.0, margin_conditions=c, heading_law="standoff")
    m = margins(design.geometry, ControlGains.of(list(design.vehicle_types.values())), c, "standoff")
    assert m.terms_m["heading_recovery"] == 0.0
    assert needed_range_m(m, 10.0) <= 1.2 * 182.0
    assert main(["design", "--aircraft", "bot:speed=2,bank=15", "--safe-distance", "10", "--control-rate", "20",
                 "--turn-response", "0.6", "--peer-age", "0.65", "--heading-law", "standoff"]) == 0
    out = capsys.readouterr().out
    assert "r_phi = r_B = 26.0 m" in out and "R = 141.0 m" in out
