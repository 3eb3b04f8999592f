"""MAVProxy, the trusted outside ground station, driven from tests.

MAVProxy's ``--non-interactive`` does not read stdin, so it runs in its normal console mode
with commands written to a pipe.
"""

from __future__ import annotations

import queue
import re
import subprocess
import sys
import threading
import time


class MavProxy:
    def __init__(self, port: int, basedir, extra=()) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=tcp:127.0.0.1:{port}",
             f"--state-basedir={basedir}", "--default-modules=misc,param,wp,mode,arm,cmdlong", "--nowait",
             *extra],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=basedir)
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def expect(self, pattern: str, timeout_s: float = 40.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.output.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        raise AssertionError(f"MAVProxy never printed {pattern!r}; output:\n{''.join(self.output)}")

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=10)
