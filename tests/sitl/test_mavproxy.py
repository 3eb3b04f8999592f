"""A real outside client: MAVProxy connects, switches to GUIDED, arms and reads the position.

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

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

pytest.importorskip("MAVProxy")


class MavProxy:
    def __init__(self, port: int, basedir) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=tcp:127.0.0.1:{port}",
             f"--state-basedir={basedir}", "--default-modules=misc,param,wp,mode,arm,cmdlong", "--nowait"],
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


def test_mavproxy_guided_arm_and_position(sitl_factory, tmp_path):
    proc = sitl_factory("--speedup", "5", "--sysid", "1")
    mp = MavProxy(proc.port(), tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Received \d+ parameters")
        mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("status GLOBAL_POSITION_INT")
        m = mp.expect(r"GLOBAL_POSITION_INT \{.*lat : (-?\d+), lon : (-?\d+)")
        lat, lon = int(m.group(1)) / 1e7, int(m.group(2)) / 1e7
        assert abs(lat - (-35.363262)) < 0.01 and abs(lon - 149.165237) < 0.01

        # the vehicle itself says GUIDED and armed to a second client
        c = proc.connect()
        sitl_factory.clients.append(c)
        hb = c.recv_type("HEARTBEAT")
        assert hb.custom_mode == mavlink.PLANE_MODE_GUIDED
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        mp.stop()
