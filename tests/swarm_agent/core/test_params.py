"""The parameter rules (docs/controller.md, section 7): every rule refused (or warned) by name, with its values."""

import copy
import math
import os
import tomllib
from pathlib import Path

import pytest

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import (
    MAX_SCENARIO_BYTES,
    apply_overrides,
    initial_state,
    load_scenario,
    scenario_from_dict,
)
from tests.conftest import CONFIG

PAPER8 = tomllib.loads((CONFIG / "paper8.toml").read_text())


def paper8_with(**changes):
    """paper8's tables with dotted-key changes, e.g. {"swarm.h_alpha_m": 30}."""
    raw = copy.deepcopy(PAPER8)
    for dotted, value in changes.items():
        node = raw
        *path, last = dotted.split("__")
        for part in path:
            node = node[int(part)] if isinstance(node, list) else node[part]
        node[last] = value
    return raw


def rules_refused(raw):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(raw)
    return {v.rule for v in info.value.violations}, str(info.value)


def test_paper8_is_accepted_with_only_the_eq18_warning():
    scenario = load_scenario(CONFIG / "paper8.toml")
    assert {w.rule for w in scenario.warnings} == {"turn_rate_budget"}
    assert len(scenario.warnings) == 8


# an aircraft outside the swarm crossing it northward at 30 m/s, 100 m above the origin
INTRUDER = {"icao_address": 0xA1B2C3, "altitude_m": 100.0,
            "trajectory": {"kind": "line", "start_m": [0.0, -3000.0], "velocity_m_s": [0.0, 30.0]}}


@pytest.mark.parametrize(
    "change, rule",
    [
        ({"swarm__h_alpha_m": 30.0}, "radius_order"),  # h_alpha above R_alpha
        ({"swarm__safe_distance_m": -1.0}, "positive"),
        ({"swarm__r_alpha_m": 18.0}, "r_alpha_margin"),  # below r + 2 max r_B = 19.14
        ({"swarm__R_alpha_m": 26.0}, "R_alpha_margin"),  # above R - 2 max r_B = 24.86
        ({"swarm__sigma": 0.0}, "positive"),
        ({"vehicle_types__slow__desired_speed_m_s": 1.6}, "desired_speed"),
        ({"vehicle_types__slow__kappa_o_m_s": 0.6}, "kappa_o"),
        ({"vehicle_types__slow__r_phi_m": 7e305}, "magnitude"),  # r_phi**3 overflowed: NaN auxiliaries
        ({"vehicle_types__slow__r_phi_m": 5e-324}, "magnitude"),  # r_phi**3 was 0: the same
        ({"vehicle_types__slow__kappa_alpha_m_s": 0.2}, "kappa_alpha"),
        ({"vehicle_types__fast__gamma_m_s": 2.0}, "gamma"),
        ({"vehicle_types__fast__r_b_m": -7.57}, "positive"),
        ({"scenario__law": "eq10"}, "law"),
        ({"scenario__heading_law": "eq16"}, "heading_law"),
        ({"vehicles__0__id": 0}, "vehicle_id"),
        ({"vehicles__1__id": 1}, "vehicle_id"),
        ({"vehicles__0__type": "heavy"}, "vehicle_type"),
        ({"vehicles__0__icao_address": 0x1000000}, "icao_address"),
        ({"intruders": [{**INTRUDER, "icao_address": 0}]}, "icao_address"),
        ({"intruders": [INTRUDER, INTRUDER]}, "icao_address"),
        ({"vehicles__0__icao_address": 0xA1B2C3, "intruders": [INTRUDER]}, "icao_address"),
        ({"intruders": [{**INTRUDER, "trajectory": {"kind": "spiral"}}]}, "trajectory"),
        ({"intruders": [{**INTRUDER, "emitter_type": 20}]}, "emitter_type"),
        ({"intruders": [{k: v for k, v in INTRUDER.items() if k != "altitude_m"}]}, "missing"),
        ({"intruders": [{**INTRUDER, "speed_m_s": 30.0}]}, "unknown_key"),
        ({"vehicles__0__icao_address": 0xA1B2C3, "vehicles__1__icao_address": 0xA1B2C3}, "icao_address"),
        ({"vehicles__0__trajectory": {"kind": "spiral"}}, "trajectory"),
        ({"vehicles__0__kappa_o_m_s": "fast"}, "number"),
        ({"swarm__comm_rnage_m": 40.0}, "unknown_key"),
    ],
)
def test_each_broken_rule_is_refused_by_name(change, rule):
    rules, _ = rules_refused(paper8_with(**change))
    assert rule in rules


@pytest.mark.parametrize(
    "change, rule",
    [
        ({"vehicles__0__type": {"slow": 1}}, "vehicle_type"),
        ({"origin": {"alt_m": "high"}}, "origin"),
        ({"origin": {"alt_m": math.inf}}, "origin"),
        ({"origin": {"lat_deg": True}}, "origin"),
        ({"vehicles__0__initial_position_m": [0.0, math.nan]}, "type"),
        ({"vehicles__0__initial_position_m": [2e6, 0.0]}, "type"),
        ({"agent": "fast"}, "type"),
        ({"radio": [1, 2]}, "type"),
    ],
)
def test_a_value_of_the_wrong_type_is_refused_by_name_not_raised(change, rule):
    rules, _ = rules_refused(paper8_with(**change))
    assert rule in rules


def test_range_margin_is_refused_when_R_minus_r_is_too_small():
    raw = paper8_with(swarm__comm_range_m=30.0, swarm__R_alpha_m=24.0, swarm__h_alpha_m=21.0)
    rules, _ = rules_refused(raw)
    assert "range_margin" in rules


def test_track_faster_than_desired_speed_is_refused():
    raw = paper8_with(vehicles__0__trajectory={"kind": "line", "start_m": [-80.0, 0.0], "velocity_m_s": [1.2, 0.0]})
    rules, text = rules_refused(raw)
    assert "track_speed" in rules and "1.2" in text


def test_every_violation_is_listed_with_its_values():
    raw = paper8_with(vehicle_types__slow__kappa_o_m_s=0.6, vehicle_types__fast__gamma_m_s=2.0)
    rules, text = rules_refused(raw)
    assert {"kappa_o", "gamma"} <= rules
    assert "kappa_o=0.6" in text and "gamma=2" in text
    assert "vehicles[id=1]" in text and "vehicles[id=5]" in text


def test_table_one_kappa_alpha_on_the_edge_is_accepted():
    # Table I: kappa_alpha = v - v_d - kappa_o exactly (0.15 and 0.06); float round-off must not refuse it.
    scenario = load_scenario(CONFIG / "paper8.toml")
    p = scenario.vehicles[4].params
    assert p.kappa_alpha_m_s == pytest.approx(p.speed_m_s - p.desired_speed_m_s - p.kappa_o_m_s)


def test_eq18_budget_breach_is_a_warning_not_a_refusal():
    scenario = load_scenario(CONFIG / "paper8.toml")
    assert all(w.severity == "warn" for w in scenario.warnings)


def test_initial_auxiliaries_closer_than_r_alpha_refuse_to_start():
    raw = paper8_with(vehicles__1__trajectory={"kind": "line", "start_m": [-80.0, 10.0], "velocity_m_s": [1.0, 0.0]})
    scenario = scenario_from_dict(raw)
    with pytest.raises(ConfigError) as info:
        initial_state(scenario)
    assert "initial_aux_separation" in {v.rule for v in info.value.violations}
    assert "vehicles 1 and 2" in str(info.value)


def test_r_alpha_and_R_alpha_default_to_theorem_5_1():
    raw = paper8_with()
    for key in ("r_alpha_m", "R_alpha_m", "h_alpha_m"):
        del raw["swarm"][key]
    g = scenario_from_dict(raw).geometry
    assert g.r_alpha_m == pytest.approx(4 + 2 * 7.57)
    assert g.R_alpha_m == pytest.approx(40 - 2 * 7.57)
    assert g.h_alpha_m == pytest.approx(22.0)


def test_override_changes_one_value(tmp_path):
    scenario = load_scenario(CONFIG / "paper8.toml", ["swarm.h_alpha_m=21.5", "vehicles.3.gamma_m_s=0.1"])
    assert scenario.geometry.h_alpha_m == 21.5
    assert scenario.vehicle(3).params.gamma_m_s == 0.1
    assert scenario.vehicle(2).params.gamma_m_s == 0.02


def test_override_naming_a_missing_vehicle_is_refused():
    with pytest.raises(ConfigError, match="no vehicle with id 42"):
        load_scenario(CONFIG / "paper8.toml", ["vehicles.42.gamma_m_s=0.1"])


def test_override_through_a_value_that_is_not_a_table_is_refused():
    raw = paper8_with()
    with pytest.raises(ConfigError, match="does not name a table field"):
        apply_overrides(raw, ["scenario.name.x=1"])


def test_variant_extends_its_base_and_changes_only_what_it_says():
    base = load_scenario(CONFIG / "paper8.toml")
    variant = load_scenario(CONFIG / "paper8_gamma_max.toml")
    assert [v.params.gamma_m_s for v in variant.vehicles] == [1.35] * 4 + [1.94] * 4
    assert variant.geometry == base.geometry
    assert [v.trajectory for v in variant.vehicles] == [v.trajectory for v in base.vehicles]


@pytest.mark.parametrize("content", [b"[scenario]\nextends = \"a\\u0000b\"\n", b"name = \"\xff\"\n"])
def test_a_file_that_cannot_be_read_as_toml_is_refused(tmp_path, content):
    """Not UTF-8, or extending a path with a NUL in it: ValueErrors that are not TOML's."""
    bad = tmp_path / "bad.toml"
    bad.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        load_scenario(bad)
    assert [v.rule for v in info.value.violations] == ["toml"]


def _extending(tmp_path, base) -> Path:
    variant = tmp_path / "variant.toml"
    variant.write_text(f'[scenario]\nextends = "{base}"\n')
    return variant


def test_extends_naming_a_fifo_is_refused_unread(tmp_path):
    fifo = tmp_path / "base.toml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer came
    with pytest.raises(ConfigError, match="not a regular file") as info:
        load_scenario(_extending(tmp_path, fifo))
    assert [v.rule for v in info.value.violations] == ["file"]


def test_extends_naming_a_device_is_refused_unread(tmp_path):
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario(_extending(tmp_path, "/dev/zero"))  # reading it would never end


def test_a_scenario_over_the_size_limit_is_refused_unread(tmp_path):
    big = tmp_path / "base.toml"
    with big.open("wb") as fh:
        fh.truncate(MAX_SCENARIO_BYTES + 1)
    with pytest.raises(ConfigError, match="over the") as info:
        load_scenario(_extending(tmp_path, big))
    assert [v.rule for v in info.value.violations] == ["file"]


def test_malformed_toml_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[swarm\ncomm_range_m = 4")
    with pytest.raises(ConfigError, match="bad.toml"):
        load_scenario(bad)


@pytest.mark.parametrize("name", ["paper8", "paper8_gamma_max", "headon2", "crossing4", "fixedwing6"])
def test_shipped_scenarios_load_and_start(name):
    scenario = load_scenario(CONFIG / f"{name}.toml")
    state = initial_state(scenario)
    assert state.aux_position_m.shape == (len(scenario.vehicles), 2)


def test_paper8_headings_are_all_reachable_by_remark_4_1():
    assert initial_state(load_scenario(CONFIG / "paper8.toml")).heading_matched.all()


def test_a_westbound_start_inside_r_phi_is_flagged_unmatched():
    # phi = pi needs theta0 = pi / s(D0) > pi when D0 = r_B < r_phi: the cut of eq. 15.
    state = initial_state(load_scenario(CONFIG / "headon2.toml"))
    assert state.heading_matched.tolist() == [True, False]
    assert [(w.rule, w.severity) for w in state.warnings] == [("initial_heading", "warn")]
    assert state.warnings[0].message.startswith("vehicles[id=2]: initial heading 3.142 rad")


def test_fixedwing_turn_rate_limits_follow_a_45_degree_bank():
    scenario = load_scenario(CONFIG / "fixedwing6.toml")
    for v in scenario.vehicles:
        assert 18.0 <= v.params.speed_m_s <= 25.0
        assert v.params.turn_rate_limit_rad_s == pytest.approx(9.80665 * math.tan(math.radians(45)) / v.params.speed_m_s)
    assert not scenario.warnings  # designed to satisfy eq. 18 as well


def test_an_intruder_flies_its_trajectory_at_its_altitude_and_is_known_by_its_address():
    from swarm_agent.config.scenario import scenario_from_dict
    scenario = scenario_from_dict(paper8_with(intruders=[{**INTRUDER, "emitter_type": 14}]))
    [intruder] = scenario.intruders
    assert (intruder.icao_address, intruder.altitude_m, intruder.emitter_type) == (0xA1B2C3, 100.0, 14)
    assert intruder.trajectory.position(100.0).tolist() == [0.0, 0.0]
    assert intruder.trajectory_table == INTRUDER["trajectory"]
