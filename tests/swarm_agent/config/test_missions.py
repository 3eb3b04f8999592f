"""Mission files (swarm_agent/config/missions.py): QGroundControl .plan and Mission Planner
.waypoints read into the same track; malformed files refused naming the file, item and rule."""

import json
from pathlib import Path

import pytest

from swarm_agent.config.missions import mission_track, read_mission
from swarm_agent.core.frames import CMAC
from swarm_agent.core.missions import MissionError

MISSIONS = Path(__file__).parent / "missions"


def refusal(path):
    with pytest.raises(MissionError) as exc:
        mission_track(path, CMAC, 10.0, False)
    assert exc.value.source == str(path)
    return exc.value


def plan_text(**changes):
    plan = json.loads((MISSIONS / "square.plan").read_text())
    for dotted, value in changes.items():
        node, *path = dotted.split("__")
        target = plan
        for key in [node, *path][:-1]:
            target = target[int(key)] if isinstance(target, list) else target[key]
        last = [node, *path][-1]
        target[int(last) if isinstance(target, list) else last] = value
    return json.dumps(plan)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_plan_and_a_waypoints_file_of_one_mission_give_the_same_track():
    plan = mission_track(MISSIONS / "square.plan", CMAC, 10.0, True)
    waypoints = mission_track(MISSIONS / "square.waypoints", CMAC, 10.0, True)
    assert plan == waypoints
    assert plan.terms[0].waypoints_m[1] == pytest.approx((300.0, 0.0), abs=0.02)


def test_home_is_left_out_of_the_waypoints():
    items = read_mission(MISSIONS / "square.waypoints")
    assert [i.seq for i in items] == [1, 2, 3, 4] and items[0].where == "line 3"
    assert len(read_mission(MISSIONS / "square.plan")) == 4  # plannedHomePosition is not an item


def test_a_takeoff_item_is_refused_naming_its_line():
    error = refusal(MISSIONS / "takeoff.waypoints")
    (v,) = error.violations
    assert (v.rule, v.item) == ("mission_command", "line 3") and "NAV_TAKEOFF" in v.message


def test_a_survey_is_refused_as_a_complex_item():
    (v,) = refusal(MISSIONS / "survey.plan").violations
    assert (v.rule, v.item) == ("plan_complex_item", "mission.items[2]") and "survey" in v.message


def test_a_plan_of_another_version_is_refused(tmp_path):
    (v,) = refusal(write(tmp_path, "v2.plan", plan_text(version=2))).violations
    assert v.rule == "plan_version" and "version 2" in v.message


def test_a_plan_of_another_mission_version_is_refused(tmp_path):
    (v,) = refusal(write(tmp_path, "m1.plan", plan_text(mission__version=1))).violations
    assert (v.rule, v.item) == ("plan_version", "mission.version")


def test_a_plan_item_without_seven_params_is_refused(tmp_path):
    (v,) = refusal(write(tmp_path, "p.plan", plan_text(mission__items__1__params=[0, 0, 0]))).violations
    assert (v.rule, v.item) == ("plan_item", "mission.items[1]")


def test_a_plan_waypoint_without_a_latitude_is_refused(tmp_path):
    params = [0, 0, 0, None, None, 149.1, 100]
    (v,) = refusal(write(tmp_path, "p.plan", plan_text(mission__items__0__params=params))).violations
    assert (v.rule, v.item) == ("plan_item", "mission.items[0]") and "latitude" in v.message


def test_a_file_neither_json_nor_waypoints_is_refused(tmp_path):
    (v,) = refusal(write(tmp_path, "x.plan", "<kml/>")).violations
    assert v.rule == "mission_format"


def test_a_missing_file_is_refused_naming_it(tmp_path):
    (v,) = refusal(tmp_path / "absent.plan").violations
    assert v.rule == "mission_file"


def test_a_waypoints_file_of_another_version_is_refused(tmp_path):
    text = (MISSIONS / "square.waypoints").read_text().replace("QGC WPL 110", "QGC WPL 120")
    (v,) = refusal(write(tmp_path, "w.waypoints", text)).violations
    assert (v.rule, v.item) == ("waypoints_version", "line 1")


def test_a_short_waypoints_line_is_refused_naming_it(tmp_path):
    lines = (MISSIONS / "square.waypoints").read_text().splitlines()
    lines[3] = "\t".join(lines[3].split("\t")[:8])
    (v,) = refusal(write(tmp_path, "w.waypoints", "\n".join(lines))).violations
    assert (v.rule, v.item) == ("waypoints_line", "line 4")


def test_waypoints_out_of_sequence_are_refused(tmp_path):
    lines = (MISSIONS / "square.waypoints").read_text().splitlines()
    lines[2], lines[3] = lines[3], lines[2]
    violations = refusal(write(tmp_path, "w.waypoints", "\n".join(lines))).violations
    assert [(v.rule, v.item) for v in violations][0] == ("waypoints_sequence", "line 3")


def test_a_waypoints_file_with_only_home_is_refused_as_empty(tmp_path):
    text = "\n".join((MISSIONS / "square.waypoints").read_text().splitlines()[:2])
    (v,) = refusal(write(tmp_path, "w.waypoints", text)).violations
    assert v.rule == "mission_empty"


def test_a_device_is_refused_without_being_read():
    (v,) = refusal(Path("/dev/zero")).violations
    assert v.rule == "mission_file" and "not a regular file" in v.message
