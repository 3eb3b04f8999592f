"""Test harness: the SITL as a real subprocess and a pymavlink client.

Waits are in simulated time (read from the vehicle's time_boot_ms), like ArduPilot autotest's
wait_mode / wait_heading, with a generous wall-clock cap so that a broken SITL fails a test
instead of hanging it.
"""

from __future__ import annotations

import math
import os
import queue
import subprocess
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from sim_bridge.sitl.launch import FREE_LOOPBACK_ENDPOINT, read_ready_lines  # noqa: E402
from swarm_agent.autopilots import arduplane  # noqa: E402

REPO = Path(__file__).resolve().parents[3]
WALL_CAP_S = 60.0
GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER


class SitlProcess:
    """A SITL command (``sim_bridge.sitl.launch.command``), each of its ``count`` aircraft on a free
    loopback port unless the command names endpoints (port 0, read back from stdout)."""

    def __init__(self, cmd: list[str], log_path: Path, count: int = 1) -> None:
        if not any(a == "--endpoint" for a in cmd):
            cmd = cmd + ["--endpoint", FREE_LOOPBACK_ENDPOINT] * count
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=self._log, text=True,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._drain, daemon=True).start()
        self.endpoints = read_ready_lines(self.lines, self.proc, count)
        if len(self.endpoints) < count:
            self.stop()
            raise RuntimeError(f"SITL did not start: {log_path.read_text()}")

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.strip())

    def port(self, sysid: int | None = None) -> int:
        url = self.endpoints[sysid] if sysid is not None else next(iter(self.endpoints.values()))
        return int(url.rsplit(":", 1)[1])

    def connect(self, sysid: int | None = None, **kw) -> "Client":
        return Client(self.port(sysid), **kw)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()


class Client:
    """A GCS-side pymavlink connection with simulated-time waits."""

    def __init__(self, port: int, signing_key: bytes | None = None) -> None:
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=GCS_SYSID,
                                               source_component=GCS_COMPID, retries=20)
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.sim_ms = 0
        self.statustexts: list[str] = []
        self.last: dict[str, object] = {}
        self.hb = self.wait(lambda m: m.get_type() == "HEARTBEAT", sim_timeout_s=10)
        self.sysid = self.hb.get_srcSystem()

    @property
    def sim_s(self) -> float:
        return self.sim_ms / 1000.0

    @property
    def mav(self):
        return self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def _recv(self, wall_timeout: float = 0.5):
        return self._recv_done(self.conn.recv_match(blocking=True, timeout=wall_timeout))

    def _recv_done(self, m):
        if m is None or m.get_type() == "BAD_DATA":
            return None
        t = getattr(m, "time_boot_ms", None)
        if t is not None and m.get_srcSystem() != GCS_SYSID:
            self.sim_ms = max(self.sim_ms, t)
        if m.get_type() == "STATUSTEXT":
            self.statustexts.append(m.text)
        self.last[m.get_type()] = m
        return m

    def drain(self) -> None:
        """Read what has queued up (so that simulated time is current before a request)."""
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                return
            self._recv_done(m)

    def wait(self, pred, sim_timeout_s: float = 20.0, what: str = "condition"):
        """First message for which pred(msg) is true, within sim_timeout_s of simulated time."""
        start_sim = self.sim_s if self.sim_ms else None  # unknown until a timestamped message
        wall_deadline = time.monotonic() + WALL_CAP_S
        while time.monotonic() < wall_deadline:
            m = self._recv()
            if m is not None and pred(m):
                return m
            if start_sim is None:
                start_sim = self.sim_s if self.sim_ms else None
            elif self.sim_s - start_sim > sim_timeout_s:
                break
        raise AssertionError(f"timed out waiting for {what} (sim {self.sim_s - (start_sim or 0):.1f} s)")

    def collect(self, sim_duration_s: float, msg_type: str | None = None) -> list:
        """Messages (of a type) received during the next sim_duration_s of simulated time."""
        out = []
        end = self.sim_s + sim_duration_s
        wall_deadline = time.monotonic() + WALL_CAP_S
        while self.sim_s < end and time.monotonic() < wall_deadline:
            m = self._recv()
            if m is not None and (msg_type is None or m.get_type() == msg_type):
                out.append(m)
        return out

    def sleep_sim(self, seconds: float) -> None:
        self.collect(seconds)

    def recv_type(self, msg_type: str, sim_timeout_s: float = 10.0, pred=lambda m: True):
        return self.wait(lambda m: m.get_type() == msg_type and pred(m), sim_timeout_s, msg_type)

    # commands ---------------------------------------------------------------------------
    def _ack(self, command: int, sim_timeout_s: float) -> int:
        ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                        sim_timeout_s, f"COMMAND_ACK for {command}")
        assert ack.target_system == GCS_SYSID and ack.target_component == GCS_COMPID
        return ack.result

    def command_long(self, command: int, *params: float, target: int | None = None, component: int = 1,
                     sim_timeout_s: float = 5.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        self.mav.command_long_send(self.sysid if target is None else target, component, command, 0, *p)
        return self._ack(command, sim_timeout_s)

    def hand_back(self, sim_timeout_s: float = 5.0) -> int:
        """DO_GUIDED_MASTER naming the aircraft's companion computer, sent to it: the agent may
        command again."""
        companion = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
        return self.command_long(mavlink.MAV_CMD_DO_GUIDED_MASTER, self.sysid, companion, component=companion,
                                 sim_timeout_s=sim_timeout_s)

    def command_int(self, command: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                    frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, sim_timeout_s: float = 5.0) -> int:
        self.drain()
        self.mav.command_int_send(self.sysid, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return self._ack(command, sim_timeout_s)

    def set_mode(self, name: str) -> int:
        mode = arduplane.MODE_NUMBERS[name]
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def wait_mode(self, name: str, sim_timeout_s: float = 10.0):
        mode = arduplane.MODE_NUMBERS[name]
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == mode, sim_timeout_s,
                         f"mode {name}")

    def set_interval(self, msg_id: int, rate_hz: float) -> None:
        interval = -1 if rate_hz <= 0 else 1e6 / rate_hz
        assert self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval) == \
            mavlink.MAV_RESULT_ACCEPTED

    def wait_heading(self, heading_deg: float, tol_deg: float = 2.0, sim_timeout_s: float = 30.0):
        def close(m):
            return m.get_type() == "VFR_HUD" and abs((m.heading - heading_deg + 180) % 360 - 180) <= tol_deg
        return self.wait(close, sim_timeout_s, f"heading {heading_deg}")

    # parameters -------------------------------------------------------------------------
    def param_get(self, name: str, sim_timeout_s: float = 5.0) -> float:
        self.drain()
        self.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        return self.recv_type("PARAM_VALUE", sim_timeout_s, lambda m: m.param_id == name).param_value

    def param_set(self, name: str, value: float, sim_timeout_s: float = 5.0) -> float:
        self.drain()
        self.mav.param_set_send(self.sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        return self.recv_type("PARAM_VALUE", sim_timeout_s, lambda m: m.param_id == name).param_value


def heading_diff_deg(a: float, b: float) -> float:
    """a - b wrapped to [-180, 180)."""
    return (a - b + 180.0) % 360.0 - 180.0


def yaw_deg(att) -> float:
    return math.degrees(att.yaw) % 360.0


