"""Refusals (``swarm_agent/config/errors.py``)."""

from __future__ import annotations

import pickle

from swarm_agent.config.errors import ConfigError, Violation


def test_a_refusal_crosses_to_another_process_whole():
    error = ConfigError([Violation("positive", "campaign.duration_s: must be > 0"), "free text"], "spec.toml")
    back = pickle.loads(pickle.dumps(error))
    assert back.violations == error.violations and back.source == "spec.toml" and str(back) == str(error)
