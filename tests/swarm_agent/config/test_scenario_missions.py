"""Scenario trajectories from missions: ``{ mission = FILE | "autopilot", speed_m_s, loop }``."""

import shutil

import pytest

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import AutopilotMission, load_scenario
from swarm_agent.core.trajectories import Polyline
from tests.conftest import CONFIG
from tests.swarm_agent.config.test_missions import MISSIONS


def scenario_with(tmp_path, trajectory: str, extra: str = "", name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(f"""
[scenario]
extends = "{CONFIG / 'sitl_headon.toml'}"

[[vehicles]]
id = 1
type = "uav"
initial_heading_rad = 0.0
trajectory = {trajectory}
{extra}
""")
    return path


def test_the_example_scenario_flies_a_plan_and_a_waypoints_file():
    scenario = load_scenario(CONFIG / "sitl_headon_missions.toml")
    east, west = (v.trajectory.terms[0] for v in scenario.vehicles)
    assert isinstance(east, Polyline) and east.waypoints_m[0] == pytest.approx((-1500, 0), abs=0.02)
    assert west.waypoints_m[-1] == pytest.approx((-1500, 0), abs=0.02) and east.speed_m_s == 6.0


def test_a_mission_file_is_found_relative_to_the_scenario_that_names_it(tmp_path):
    (tmp_path / "tracks").mkdir()
    shutil.copy(MISSIONS / "square.plan", tmp_path / "tracks" / "v1.plan")
    path = scenario_with(tmp_path, '{ mission = "tracks/v1.plan", speed_m_s = 5.0, loop = true }')
    (vehicle,) = load_scenario(path).vehicles
    assert vehicle.trajectory.terms[0].loop and vehicle.initial_position_m == pytest.approx((-300, 0), abs=0.02)


def test_a_variant_keeps_its_base_s_mission_files_relative_to_the_base(tmp_path):
    (tmp_path / "base").mkdir()
    shutil.copy(MISSIONS / "square.waypoints", tmp_path / "base" / "sq.waypoints")
    base = scenario_with(tmp_path / "base", '{ mission = "sq.waypoints", speed_m_s = 5.0 }')
    variant = tmp_path / "variant.toml"
    variant.write_text(f'[scenario]\nextends = "{base}"\nduration_s = 30.0\n')
    assert load_scenario(variant).vehicles[0].trajectory.terms[0].speed_m_s == 5.0


def test_a_bad_mission_file_is_refused_with_the_vehicle_the_file_and_the_item(tmp_path):
    path = scenario_with(tmp_path, f'{{ mission = "{MISSIONS / "takeoff.waypoints"}", speed_m_s = 5.0 }}')
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    (v,) = exc.value.violations
    assert v.rule == "mission_command" and v.item == "line 3"
    assert "vehicles[id=1].trajectory.mission" in v.message and "takeoff.waypoints" in v.message


def test_a_mission_faster_than_the_desired_speed_breaks_the_vehicle_s_rule(tmp_path):
    path = scenario_with(tmp_path, f'{{ mission = "{MISSIONS / "square.plan"}", speed_m_s = 9.0 }}')
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "vehicles[id=1]" in str(exc.value)


def test_a_mission_table_refuses_unknown_keys(tmp_path):
    path = scenario_with(tmp_path, f'{{ mission = "{MISSIONS / "square.plan"}", speed_m_s = 5.0, kind = "line" }}')
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert [v.rule for v in exc.value.violations] == ["unknown_key"]


def test_an_autopilot_mission_is_left_to_the_agent(tmp_path):
    path = scenario_with(tmp_path, '{ mission = "autopilot", speed_m_s = 5.0, loop = true }',
                         "initial_position_m = [0.0, 0.0]")
    (vehicle,) = load_scenario(path).vehicles
    assert vehicle.trajectory is None and vehicle.mission == AutopilotMission(5.0, True)


def test_an_autopilot_mission_needs_the_initial_position(tmp_path):
    path = scenario_with(tmp_path, '{ mission = "autopilot", speed_m_s = 5.0 }')
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "initial_position_m" in str(exc.value)


def test_whoever_needs_every_track_refuses_an_autopilot_mission_naming_the_vehicle(tmp_path):
    path = scenario_with(tmp_path, '{ mission = "autopilot", speed_m_s = 5.0 }', "initial_position_m = [0.0, 0.0]")
    with pytest.raises(ConfigError) as exc:
        load_scenario(path).require_file_tracks("swarm-sim batch")
    (v,) = exc.value.violations
    assert v.rule == "autopilot_mission" and "vehicles[id=1]" in v.message and "swarm-sim batch" in v.message


def test_an_autopilot_mission_is_a_warning_that_batch_and_swarm_runs_refuse_it(tmp_path):
    path = scenario_with(tmp_path, '{ mission = "autopilot", speed_m_s = 5.0 }', "initial_position_m = [0.0, 0.0]")
    (w,) = load_scenario(path).warnings
    assert w.rule == "autopilot_mission" and w.severity == "warn" and "swarm-sim batch and run" in w.message
