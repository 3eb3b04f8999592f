"""The [agent] section: each field's rule, the control loop's scheduling, the peer area cells."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from swarm_agent.agent import PEER_AREA_MARGIN_S, check_peer_area_cells
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario
from swarm_agent.timing import use_realtime_priority

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("value", [-1, 100, 2.5, True, "10"])
def test_a_realtime_priority_outside_0_to_99_is_refused_naming_the_field(value):
    with pytest.raises(ConfigError, match=r"agent\.realtime_priority: an integer 0 \(off\) to 99"):
        AgentSettings.from_dict({"realtime_priority": value})


def test_realtime_priority_is_off_by_default():
    assert AgentSettings().realtime_priority == 0


def test_realtime_priority_applies_to_the_calling_thread_only():
    if not hasattr(os, "sched_setscheduler"):
        pytest.skip("no POSIX real-time scheduling on this platform")
    seen = {}

    def loop_thread():
        seen["applied"] = use_realtime_priority(10)
        seen["policy"] = os.sched_getscheduler(0)
        seen["priority"] = os.sched_getparam(0).sched_priority

    t = threading.Thread(target=loop_thread)
    t.start()
    t.join()
    if not seen["applied"]:
        pytest.skip("SCHED_FIFO refused here (no CAP_SYS_NICE)")
    assert (seen["policy"], seen["priority"]) == (os.SCHED_FIFO, 10)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this (the test's) thread is untouched


@pytest.mark.parametrize("value", [-1.0, float("inf"), float("nan"), True, "1600"])
def test_a_peer_area_cell_that_is_not_a_distance_is_refused_naming_the_field(value):
    with pytest.raises(ConfigError, match=r"agent\.peer_area_cell_m: 0 \(off\) or a finite side"):
        AgentSettings.from_dict({"peer_area_cell_m": value})


def test_peer_area_cells_are_off_by_default():
    assert AgentSettings().peer_area_cell_m == 0.0


def _headon():
    return load_scenario(ROOT / "config" / "sitl_headon.toml")  # R = 1545 m, 12 m/s aircraft


def test_peer_area_cells_smaller_than_the_range_plus_margin_are_refused():
    needed = 1545.0 + 2 * 12.0 * PEER_AREA_MARGIN_S
    with pytest.raises(ConfigError, match=r"agent\.peer_area_cell_m: 1545 m would miss peers in range"):
        check_peer_area_cells(_headon(), AgentSettings(peer_area_cell_m=1545.0))
    check_peer_area_cells(_headon(), AgentSettings(peer_area_cell_m=needed))


def test_peer_area_cells_are_checked_against_a_longer_simulated_radio_range():
    with pytest.raises(ConfigError, match=r"the range 2000 m"):
        check_peer_area_cells(_headon(), AgentSettings(peer_area_cell_m=1600.0), range_m=2000.0)


def test_slow_publication_widens_the_margin_the_area_cells_need():
    slow = AgentSettings(peer_area_cell_m=1600.0, publish_rate_hz=0.5)  # cells follow every 2 s
    with pytest.raises(ConfigError, match=r"2 x 12 m/s x 4 s = 1641 m"):
        check_peer_area_cells(_headon(), slow)


@pytest.mark.parametrize("value", ["", "my swarm", "a/b", "s*", 7])
def test_a_swarm_id_that_is_not_one_key_chunk_is_refused_naming_the_field(value):
    with pytest.raises(ConfigError, match=r"agent\.swarm_id: one key chunk"):
        AgentSettings.from_dict({"swarm_id": value})


@pytest.mark.parametrize("value", [0, -0.5, float("nan"), True])
def test_a_turn_efficiency_that_is_not_a_positive_number_is_refused_naming_the_field(value):
    problems = AgentSettings(turn_efficiency=value).check()
    assert [p.rule for p in problems] == ["positive"] and "agent.turn_efficiency" in problems[0].message


def test_the_turn_rate_limit_must_be_reachable_at_the_airframes_turn_efficiency():
    from swarm_agent.agent import check_turn_rate_reachable

    scenario = load_scenario(ROOT / "config" / "arduplane_headon2.toml")
    check_turn_rate_reachable(scenario, 1, AgentSettings(bank_limit_deg=55.0, turn_efficiency=0.72))
    with pytest.raises(ConfigError, match="turn_rate_reachable|0.72 g tan"):
        check_turn_rate_reachable(scenario, 1, AgentSettings(bank_limit_deg=55.0, turn_efficiency=0.6))


@pytest.mark.parametrize("key, value", [("setpoint_mode", "heading"), ("heading_lookahead_s", 1.0)])
def test_the_retired_heading_mode_is_refused_saying_why(key, value):
    with pytest.raises(ConfigError) as raised:
        AgentSettings.from_dict({key: value})
    (violation,) = raised.value.violations
    assert violation.rule == "retired"
    assert f"agent.{key}: retired:" in violation.message and "never lapses" in violation.message
