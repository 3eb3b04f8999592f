"""A ground station's view of one autopilot for the conformance tests: a pymavlink connection
with waits on the autopilot's own time (``time_boot_ms``), capped by the wall clock so that a
broken autopilot fails a test instead of hanging it."""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

WALL_CAP_S = 30.0


def metres(a, b) -> float:
    """Between two messages' positions, lat/lon (or lat_int/lon_int) in 1e-7 degrees (flat earth)."""
    lat_a, lon_a = getattr(a, "lat_int", None) or a.lat, getattr(a, "lon_int", None) or a.lon
    lat_b, lon_b = getattr(b, "lat_int", None) or b.lat, getattr(b, "lon_int", None) or b.lon
    return math.hypot((lat_a - lat_b) * 0.0111, (lon_a - lon_b) * 0.0111 * math.cos(math.radians(lat_a / 1e7)))


class Timeout(AssertionError):
    pass


class AutopilotClient:
    def __init__(self, conn, sysid: int) -> None:
        self.conn = conn
        self.sysid = sysid
        self.sim_ms = 0
        self.last: dict[str, object] = {}

    @property
    def sim_s(self) -> float:
        return self.sim_ms / 1000.0

    def _take(self, m):
        """Keep the autopilot's message (its time advances the clock); None for anything else."""
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.sysid:
            return None
        t = getattr(m, "time_boot_ms", None)
        if t is not None:
            self.sim_ms = max(self.sim_ms, t)
        self.last[m.get_type()] = m
        return m

    def _recv(self):
        return self._take(self.conn.recv_match(blocking=True, timeout=0.2))

    def drain(self) -> None:
        while (m := self.conn.recv_match(blocking=False)) is not None:
            self._take(m)

    def _clock(self) -> int:
        """The autopilot's time now (reading, and dropping, messages until its first timestamped one)."""
        wall_end = time.monotonic() + WALL_CAP_S
        while not self.sim_ms and time.monotonic() < wall_end:
            self._recv()
        if not self.sim_ms:
            raise Timeout("no timestamped message from the autopilot")
        return self.sim_ms

    def wait(self, pred, sim_s: float = 10.0, what: str = "condition"):
        start = self.sim_ms or None  # unknown until the first timestamped message
        wall_end = time.monotonic() + WALL_CAP_S
        while time.monotonic() < wall_end:
            m = self._recv()
            if m is not None and pred(m):
                return m
            if start is None:
                start = self.sim_ms or None
            elif (self.sim_ms - start) / 1000.0 > sim_s:
                break
        start = start or 0
        seen = {k: v.to_dict() for k, v in self.last.items() if k in ("HEARTBEAT", "COMMAND_ACK", "STATUSTEXT")}
        raise Timeout(f"timed out waiting for {what} ({(self.sim_ms - start) / 1000.0:.1f} s of autopilot time "
                      f"from {start / 1000.0:.1f} s); last seen: {seen}")

    def collect(self, sim_s: float, msg_type: str) -> list:
        out, end = [], self._clock() + sim_s * 1000.0
        wall_end = time.monotonic() + WALL_CAP_S
        while self.sim_ms < end and time.monotonic() < wall_end:
            m = self._recv()
            if m is not None and m.get_type() == msg_type:
                out.append(m)
        return out

    def collect_sending(self, sim_s: float, msg_type: str, send, every_s: float) -> list:
        """As collect, calling ``send()`` every ``every_s`` of the autopilot's time (first at once)."""
        out, end = [], self._clock() + sim_s * 1000.0
        next_ms = self.sim_ms
        wall_end = time.monotonic() + WALL_CAP_S
        while self.sim_ms < end and time.monotonic() < wall_end:
            if self.sim_ms >= next_ms:
                send()
                next_ms = self.sim_ms + every_s * 1000.0
            m = self._recv()
            if m is not None and m.get_type() == msg_type:
                out.append(m)
        return out

    def attitude_target(self, type_mask: int, roll_deg: float) -> None:
        """SET_ATTITUDE_TARGET of a pure roll, q = (cos r/2, sin r/2, 0, 0), rates and thrust 0."""
        half = math.radians(roll_deg) / 2
        self.conn.mav.set_attitude_target_send(self.sim_ms & 0xFFFFFFFF, self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                               type_mask, [math.cos(half), math.sin(half), 0.0, 0.0],
                                               0.0, 0.0, 0.0, 0.0)

    def heartbeat(self):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT"
                         and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1, what="HEARTBEAT")

    def _ack(self, command: int) -> int:
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                         what=f"COMMAND_ACK of {command}").result

    def command_long(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        self.conn.mav.command_long_send(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, command, 0, *p)
        return self._ack(command)

    def command_int(self, command: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                    frame=mavlink.MAV_FRAME_GLOBAL) -> int:
        self.drain()
        self.conn.mav.command_int_send(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, frame, command, 0, 0,
                                       p1, p2, p3, p4, x, y, z)
        return self._ack(command)

    def set_mode(self, mode: int) -> int:
        return self.command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def wait_mode(self, mode: int):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                         and m.custom_mode == mode, what=f"mode {mode}")

    def enter(self, mode: int) -> None:
        """In ``mode`` (selected and seen in a HEARTBEAT)."""
        assert self.set_mode(mode) == mavlink.MAV_RESULT_ACCEPTED
        self.wait_mode(mode)

    def fresh_guided(self) -> None:
        """GUIDED entered anew, through LOITER: a new target point where it is, the cruise
        airspeed, no heading hold latched."""
        self.enter(mavlink.PLANE_MODE_LOITER)
        self.enter(mavlink.PLANE_MODE_GUIDED)

    def param(self, name: str):
        self.drain()
        self.conn.mav.param_request_read_send(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, name.encode(), -1)
        return self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, what=f"PARAM_VALUE {name}")

    def rate_hz(self, msgs: list) -> float:
        """Messages per second of the autopilot's time, from their own timestamps."""
        t = [m.time_boot_ms for m in msgs]
        return (len(t) - 1) / ((t[-1] - t[0]) / 1000.0) if len(t) > 1 and t[-1] > t[0] else math.nan
