"""Campaign specs (``sim_bridge/campaign/spec.py``): the shipped ones load, a wrong field is named."""

from __future__ import annotations

import tomllib

import pytest

from sim_bridge.campaign.spec import load_spec, spec_from_dict
from swarm_agent.config.errors import ConfigError
from tests.conftest import CONFIG

SPECS = sorted((CONFIG / "campaign").glob("*.toml"))


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_the_shipped_specs_load(path):
    spec = load_spec(path)
    assert spec.campaign.name == path.stem and spec.types


def _raw() -> dict:
    return tomllib.loads((CONFIG / "campaign" / "paper_types.toml").read_text())


@pytest.mark.parametrize("table, field, value, rule", [
    ("encounters", "aircraft_max", 20, "aircraft"),
    ("encounters", "geometries", ["crossing", "spiral"], "geometry"),
    ("encounters", "geometries", 3, "geometry"),
    ("encounters", "geometries", "crossing", "geometry"),
    ("encounters", "types", ["slow", "heavy"], "types"),
    ("campaign", "law", "eq99", "law"),
    ("campaign", "heading_law", "eq16", "heading_law"),
    ("campaign", "duration_s", -1.0, "positive"),
    ("campaign", "deadlock_open_s", 0.0, "positive"),
    ("radio", "loss_probability", 1.5, "probability"),
    ("batch", "turn_lag_s", -0.1, "non_negative"),
])
def test_a_wrong_field_is_refused_naming_it_and_its_rule(table, field, value, rule):
    raw = _raw()
    raw[table][field] = value
    with pytest.raises(ConfigError) as exc:
        spec_from_dict(raw)
    assert [(v.rule, f"{table}.{field}" in v.message) for v in exc.value.violations] == [(rule, True)]


def test_an_unknown_table_is_refused():
    with pytest.raises(ConfigError, match="sitl: unknown table"):
        spec_from_dict({**_raw(), "sitl": {}})


@pytest.mark.parametrize("table", ["campaign", "encounters", "radio", "batch", "margins"])
def test_a_table_that_is_not_one_is_refused_naming_it(table):
    with pytest.raises(ConfigError) as exc:
        spec_from_dict({**_raw(), table: 5})
    assert [(v.rule, f"[{table}]" in v.message) for v in exc.value.violations] == [("type", True)]


def test_a_deadlock_needs_by_default_the_time_the_slowest_auxiliary_takes_to_cross_an_avoidance_disc():
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml")
    slowest = min(t.desired_speed_m_s for t in spec.vehicle_types.values())
    assert spec.deadlock_open_s == 2.0 * spec.geometry.h_alpha_m / slowest
    assert load_spec(CONFIG / "campaign" / "paper_types.toml", ["campaign.deadlock_open_s=90"]).deadlock_open_s == 90.0


def test_overrides_apply_before_validation():
    spec = load_spec(CONFIG / "campaign" / "paper_types.toml", ["radio.latency_s=0.2", "encounters.aircraft_max=3"])
    assert spec.radio.latency_s == 0.2 and spec.encounters.aircraft_max == 3


def test_a_spec_file_that_is_not_utf8_is_refused_naming_it(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[campaign]\nname = \"\xff\"\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        load_spec(bad)
