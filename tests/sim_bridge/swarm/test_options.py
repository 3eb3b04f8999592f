"""The checks a swarm run applies before it starts (``sim_bridge/swarm/options.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_bridge.swarm.options import simulated_envelope, swarm_sections
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.wind import WIND_RULES


CONFIG = Path(__file__).resolve().parents[3] / "config"


@pytest.mark.parametrize("wind_m_s, rules", [(0.0, set()), (6.6, set(WIND_RULES))])
def test_a_swarm_run_warns_of_each_wind_rule_the_sitl_wind_breaks(wind_m_s, rules):
    scenario = load_scenario(CONFIG / "arduplane_headon2.toml", [f"sitl.wind_speed_m_s={wind_m_s:g}"])
    warned = {w.rule for w in swarm_sections(scenario).warnings}
    assert warned & set(WIND_RULES) == rules


def test_the_encounter_designed_for_its_wind_keeps_every_wind_rule_in_it():
    scenario = load_scenario(CONFIG / "arduplane_headon2_wind.toml")
    sections = swarm_sections(scenario)
    assert sections.sitl.wind_speed_m_s == 6.6 and sections.sitl.wind_turbulence_m_s == 2.0
    assert not {w.rule for w in sections.warnings} & set(WIND_RULES)


def test_the_firmwares_envelope_is_plane_parms_and_ours_follows_the_vehicles_speed():
    firmware = simulated_envelope("arduplane", AgentSettings(), 22.0)
    assert (firmware.bank_limit_deg, firmware.airspeed_min_m_s, firmware.airspeed_max_m_s,
            firmware.stall_prevention) == (65.0, 10.0, 30.0, True)
    assert firmware.name("airspeed_max_m_s") == "AIRSPEED_MAX"
    ours = simulated_envelope("ours", AgentSettings(bank_limit_deg=40.0), 12.0)
    assert (ours.bank_limit_deg, ours.airspeed_min_m_s, ours.airspeed_max_m_s) == (40.0, 6.0, 18.0)


def test_a_wrong_traffic_table_is_refused_before_a_swarm_run_naming_its_key():
    from swarm_agent.config.errors import ConfigError
    scenario = load_scenario(CONFIG / "sitl_headon.toml", ["traffic.max_tracks=0"])
    with pytest.raises(ConfigError) as exc:
        swarm_sections(scenario)
    assert [v.rule for v in exc.value.violations] == ["max_tracks"]
    assert "traffic.max_tracks" in str(exc.value)


def test_intruders_under_the_firmware_are_warned_of_as_not_flown():
    intruder = ('intruders=[{ icao_address = 1, altitude_m = 100.0, trajectory = { kind = "line", '
                'start_m = [0.0, -2000.0], velocity_m_s = [0.0, 30.0] } }]')
    ours = load_scenario(CONFIG / "sitl_headon.toml", [intruder])
    firmware = load_scenario(CONFIG / "arduplane_headon2.toml", [intruder, "sitl.autopilot=\"arduplane\""])
    assert "intruders_not_flown" not in {w.rule for w in swarm_sections(ours).warnings}
    assert "intruders_not_flown" in {w.rule for w in swarm_sections(firmware).warnings}


def test_traffic_believed_faster_than_the_types_can_guarantee_is_warned_of_not_refused():
    # sitl_headon's least kappa_alpha is 2.4 m/s (docs/controller.md section 13)
    slow = load_scenario(CONFIG / "sitl_headon.toml", ["traffic.max_speed_m_s=2.0"])
    fast = load_scenario(CONFIG / "sitl_headon.toml", ["traffic.max_speed_m_s=60.0"])
    assert "intruder_speed_bound" not in {w.rule for w in swarm_sections(slow).warnings}
    warned = [w for w in swarm_sections(fast).warnings if w.rule == "intruder_speed_bound"]
    assert len(warned) == 1 and "traffic.max_speed_m_s = 60 m/s" in warned[0].message
    assert "intruder_speed_bound" not in {w.rule for w in swarm_sections(load_scenario(CONFIG / "sitl_headon.toml")).warnings}
