"""The [agent] section: each field's rule, and the control loop's scheduling."""

from __future__ import annotations

import os
import threading

import pytest

from swarm_agent.agent_config import AgentSettings
from swarm_agent.params import ConfigError
from swarm_agent.timing import use_realtime_priority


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
