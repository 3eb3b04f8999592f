"""Refusals (``swarm_agent/config/errors.py``)."""

from __future__ import annotations

import pickle

import pytest

from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict


def test_a_refusal_crosses_to_another_process_whole():
    error = ConfigError([Violation("positive", "campaign.duration_s: must be > 0"), "free text"], "spec.toml")
    back = pickle.loads(pickle.dumps(error))
    assert back.violations == error.violations and back.source == "spec.toml" and str(back) == str(error)


def test_a_setting_beyond_the_largest_magnitude_is_refused_naming_it():
    """A wind of 1.8e308 m/s in [sitl] passed every range check, and its square overflowed."""
    with pytest.raises(ConfigError) as info:
        settings_from_dict(AgentSettings, {"altitude_m": 1.79e308, "mission_start_s": -1e13}, "agent")
    assert [(v.rule, v.message.split(":")[0]) for v in info.value.violations] == [
        ("magnitude", "agent.altitude_m"), ("magnitude", "agent.mission_start_s")]
