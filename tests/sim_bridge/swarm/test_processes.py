"""The children of a run (sim_bridge/swarm/processes.py): their output in their logs, and nothing
of theirs left open once they are gone."""

from __future__ import annotations

import os
import sys

from sim_bridge.swarm.processes import Supervisor


def _open_descriptors() -> int:
    return len(os.listdir(f"/proc/{os.getpid()}/fd"))


def test_a_child_that_exits_leaves_its_output_in_its_log_and_no_descriptor_open(tmp_path):
    supervisor = Supervisor(tmp_path)
    before = _open_descriptors()
    for k in range(5):  # a run restarting processes for hours
        child = supervisor.spawn(f"agent-{k}", [sys.executable, "-c", f"print('ready {k}')"])
        child.proc.wait(10)
        child.pump.join(10)
        assert child.lines.get_nowait() == f"ready {k}"
    assert (tmp_path / "agent-4.log").read_text() == "ready 4\n"
    assert _open_descriptors() == before
