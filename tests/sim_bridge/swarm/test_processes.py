"""The children of a run (sim_bridge/swarm/processes.py): their output in their logs, and nothing
of theirs left open once they are gone."""

from __future__ import annotations

import os
import sys

from sim_bridge.swarm.processes import Supervisor


def _open_descriptors() -> set[tuple[str, str]]:
    """Each open descriptor with what it points at (a pipe's inode, a file's path), so that one
    an earlier test's garbage closes meanwhile is not mistaken for one of these children's."""
    fd_dir = f"/proc/{os.getpid()}/fd"
    opened = set()
    for fd in os.listdir(fd_dir):
        try:
            opened.add((fd, os.readlink(f"{fd_dir}/{fd}")))
        except FileNotFoundError:  # the listing's own descriptor, closed by now
            pass
    return opened


def test_a_child_that_exits_leaves_its_output_in_its_log_and_no_descriptor_open(tmp_path):
    supervisor = Supervisor(tmp_path)
    before = _open_descriptors()
    for k in range(5):  # a run restarting processes for hours
        child = supervisor.spawn(f"agent-{k}", [sys.executable, "-c", f"print('ready {k}')"])
        child.proc.wait(10)
        child.pump.join(10)
        assert child.lines.get_nowait() == f"ready {k}"
    assert (tmp_path / "agent-4.log").read_text() == "ready 4\n"
    assert _open_descriptors() - before == set()
