"""The child processes of a run: each started with its output pumped into its log, watched for
its exit, and stopped with the others in order."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path


class ProcessFailed(RuntimeError):
    """A SITL or agent process exited during the run; the message ends with its log."""


# Dozens of Zenoh sessions share two cores here: one receive worker and no separate acceptor
# or network runtimes per process (Zenoh's defaults are sized for one session per machine).
# A ZENOH_RUNTIME already in the environment wins.
ZENOH_RUNTIME = "(rx:(worker_threads:1),acc:(handover:app),net:(handover:app))"
ROUTER_START_S = 15.0  # wall seconds for a swarm-router child to listen



@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path
    lines: "queue.Queue[str]" = field(default_factory=queue.Queue)
    pump: threading.Thread | None = None  # copies its output into its log until it exits

    def wait_line(self, prefix: str, timeout_s: float) -> bool:
        """Whether the child printed a line starting with ``prefix`` within ``timeout_s`` wall seconds."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return False
            if line.startswith(prefix):
                return True

    def tail(self, n: int = 25) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return "(no log)"



class Supervisor:
    """Starts a run's children (their logs in ``log_dir``), reports those that exit, stops them."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: list[Child] = []
        self.failures: dict[str, str] = {}  # child name -> report

    def spawn(self, name: str, cmd: list[str]) -> Child:
        log_path = self.log_dir / f"{name}.log"
        handle = open(log_path, "w")
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=handle, text=True, start_new_session=True,
            env={"ZENOH_RUNTIME": ZENOH_RUNTIME, **os.environ, "PYTHONUNBUFFERED": "1", "MAVLINK20": "1"},
        )
        child = Child(name, proc, log_path)
        child.pump = threading.Thread(target=self._pump, args=(child, handle), daemon=True)
        child.pump.start()
        self.children.append(child)
        return child

    @staticmethod
    def _pump(child: Child, handle) -> None:
        """Until the child's output ends; then its pipe and log are closed, so that a run that
        restarts processes for hours holds no descriptor of one that is gone."""
        try:
            for line in child.proc.stdout:
                handle.write(line)
                handle.flush()
                child.lines.put(line.strip())
        finally:
            child.proc.stdout.close()
            handle.close()

    def exits(self) -> Iterator[tuple[Child, str]]:
        """Each child that has exited since it was last looked at, with its report (kept in
        ``failures``)."""
        for child in self.children:
            code = child.proc.poll()
            if code is None or child.name in self.failures:
                continue
            report = f"{child.name} exited with status {code}; its log ends:\n{child.tail()}"
            self.failures[child.name] = report
            yield child, report

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def stop(self, order: Sequence[str]) -> None:
        """SIGTERM the children group by group, by name prefix in ``order``; kill stragglers."""
        for prefix in order:
            group = [c for c in self.children if c.name.startswith(prefix)]
            for child in group:
                if child.proc.poll() is None:
                    try:
                        os.killpg(child.proc.pid, signal.SIGTERM)
                    except ProcessLookupError:
                        pass
            deadline = time.monotonic() + 10.0
            for child in group:
                try:
                    child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    os.killpg(child.proc.pid, signal.SIGKILL)
                    child.proc.wait(timeout=5)
