"""AutopilotLink without a connection (after a lost link, before reconnecting)."""

from __future__ import annotations

import time

from swarm_agent.autopilot import AutopilotLink, AutopilotSettings
from swarm_agent.frames import GeoOrigin


def test_polling_without_a_link_waits_its_timeout_instead_of_spinning():
    link = AutopilotLink(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), GeoOrigin(47.0, 8.0))
    started = time.monotonic()
    for _ in range(10):
        assert link.poll(timeout_s=0.02) == []
    assert time.monotonic() - started >= 10 * 0.02  # a loop retrying the link keeps its pace

