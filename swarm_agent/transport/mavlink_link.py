"""MAVLink link to the autopilot (ArduPlane GUIDED first): connection, streams, modes, setpoints.

This module converts between MAVLink and the typed messages of ``swarm_agent.messages`` and
does nothing else: no control, no policy. The agent speaks as the aircraft's companion computer
(same system id as the autopilot, component MAV_COMP_ID_ONBOARD_COMPUTER).

Frames: GLOBAL_POSITION_INT gives lat/lon and a NED velocity; the agent's heading phi is the
course over ground counter-clockwise from east, ``atan2(v_north, v_east)``; ATTITUDE's body
rates and angles give the Euler yaw rate psi-dot (positive turning right), and omega = -psi-dot.

Time: every Telemetry is stamped on the swarm time base (UTC), boot time plus SYSTEM_TIME's
offset; positions are dropped until the connection has had a SYSTEM_TIME with UTC in it.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import socket
import time
from collections import Counter
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink: MAVLink 2 framing from the start

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarm_agent.autopilots import arduplane  # noqa: E402
from swarm_agent.core.frames import (  # noqa: E402
    GeoOrigin,
    geodetic_to_enu,
    heading_cw_from_north_to_phi,
    phi_to_heading_cw_from_north,
    yaw_rate_to_turn_rate,
)
from swarm_agent.messages import Setpoint, Telemetry  # noqa: E402

log = logging.getLogger(__name__)

SETPOINT_MODES = ("attitude", "heading")
# The agent's HEARTBEAT system_status: commanding, not commanding, in a failsafe.
COMPANION_STATES = {"active": mavlink.MAV_STATE_ACTIVE, "standby": mavlink.MAV_STATE_STANDBY,
                    "critical": mavlink.MAV_STATE_CRITICAL}
_SLOW_GROUND_SPEED_M_S = 1.0  # below this the course is noise: use the heading instead


class AutopilotError(RuntimeError):
    """The autopilot refused or did not answer; the message says which command and why."""


@dataclass(frozen=True)
class CommandRequest:
    """One COMMAND_LONG (or COMMAND_INT with ``use_int``) to send without waiting for its answer."""

    command: int
    params: tuple[float, ...]
    use_int: bool = False


@dataclass(frozen=True)
class AutopilotSettings:
    url: str  # pymavlink URL, e.g. tcp:127.0.0.1:5760 or udpin:0.0.0.0:14551
    system_id: int  # the autopilot's MAVLink system id
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    telemetry_rate_hz: float = 20.0
    heartbeat_timeout_s: float = 3.0  # wall time without a heartbeat = link lost
    command_timeout_s: float = 1.5
    command_retries: int = 3
    signing_key_hex: str | None = None  # 64 hex digits = 32-byte MAVLink 2 signing key
    connect_timeout_s: float = 0.25  # one TCP connection attempt; the control loop waits this at most


@contextlib.contextmanager
def _socket_timeout(seconds: float):
    """Sockets created inside get this timeout: pymavlink's TCP connect has none of its own.

    The default is process-wide while it lasts (at most one connect); the agent's other threads
    (Zenoh's) open no Python sockets. pymavlink makes its sockets non-blocking after connecting."""
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(seconds)
    try:
        yield
    finally:
        socket.setdefaulttimeout(previous)


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else str(command)


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry else str(result)


class AutopilotLink:
    """One autopilot over one MAVLink connection."""

    def __init__(self, settings: AutopilotSettings, origin: GeoOrigin):
        self.settings = settings
        self.origin = origin
        self.conn = None
        self.counters: Counter[str] = Counter()
        self.mode: str | None = None
        self.armed = False
        self.last_heartbeat_wall_s: float | None = None
        self._boot_to_swarm_s: float | None = None  # SYSTEM_TIME: unix - boot
        self._yaw_rate_rad_s = 0.0
        self._acks: dict[int, int] = {}
        self.answers: dict[int, list[int]] = {}  # MAV_RESULTs per command sent by send_requests

    # --- connection --------------------------------------------------------------------

    def open(self) -> None:
        """Connect: one attempt, within ``connect_timeout_s``.

        The open and every reconnection pymavlink makes by itself (``autoreconnect``, on a
        reset or EOF) run in the control loop's thread: each is a single attempt bounded in
        time, never pymavlink's default of retries a second apart, nor a connect to a frozen or
        unreachable host that blocks for minutes."""
        s = self.settings
        try:
            with _socket_timeout(s.connect_timeout_s):
                conn = mavutil.mavlink_connection(
                    s.url, source_system=s.system_id, source_component=s.component_id, autoreconnect=True,
                    retries=0,
                )
        except OSError as exc:  # e.g. TCP connection refused: no autopilot listening (yet)
            raise AutopilotError(f"cannot open {s.url}: {exc}") from exc
        if hasattr(conn, "do_connect"):  # TCP: the reconnections pymavlink makes on its own
            connect = conn.do_connect

            def bounded_connect():
                with _socket_timeout(s.connect_timeout_s):
                    connect()
                self._boot_to_swarm_s = None  # as below: perhaps a rebooted autopilot

            conn.do_connect = bounded_connect
        self.conn = conn
        self._boot_to_swarm_s = None  # the autopilot behind a new connection may have rebooted
        if s.signing_key_hex:
            key = bytes.fromhex(s.signing_key_hex)
            if len(key) != 32:
                raise ValueError("signing key must be 32 bytes (64 hex digits)")
            self.conn.setup_signing(key, sign_outgoing=True)

    def close(self) -> None:
        conn, self.conn = self.conn, None
        if conn is not None:
            try:
                conn.close()
            except (OSError, AttributeError):  # pymavlink's tcp close after a failed reconnect: no socket
                pass

    def __enter__(self) -> "AutopilotLink":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def link_alive(self) -> bool:
        last = self.last_heartbeat_wall_s
        return last is not None and time.monotonic() - last < self.settings.heartbeat_timeout_s

    def wait_heartbeat(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll(timeout_s=min(0.2, max(0.0, deadline - time.monotonic())))
            if self.last_heartbeat_wall_s is not None:
                return
        raise AutopilotError(
            f"no heartbeat from system {self.settings.system_id} on {self.settings.url} within {timeout_s:g} s"
        )

    # --- receiving ---------------------------------------------------------------------

    def poll(self, timeout_s: float = 0.0) -> list[Telemetry]:
        """Read everything waiting (blocking up to ``timeout_s`` for the first message)."""
        out: list[Telemetry] = []
        if self.conn is None:
            # no link: wait as if nothing arrived, so that the loop keeps its pace instead of
            # spinning (under SCHED_FIFO a spinning loop would starve its core) while it retries
            if timeout_s > 0:
                time.sleep(timeout_s)
            return out
        try:
            msg = self.conn.recv_match(blocking=timeout_s > 0, timeout=timeout_s or None)
            while msg is not None:
                telemetry = self._handle(msg)
                if telemetry is not None:
                    out.append(telemetry)
                msg = self.conn.recv_match(blocking=False)
        except OSError as exc:
            # the autopilot went away and pymavlink's own reconnection was refused: drop the
            # connection; no heartbeat means link lost, and the agent's loop reconnects
            log.warning("autopilot link %s failed: %s", self.settings.url, exc)
            self.counters["link_errors"] += 1
            self.close()
        return out

    def _handle(self, msg) -> Telemetry | None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counters["bad_data"] += 1
            return None
        if msg.get_srcSystem() != self.settings.system_id:
            self.counters["other_system"] += 1
            return None
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1 and msg.type != mavlink.MAV_TYPE_GCS:
                self.last_heartbeat_wall_s = time.monotonic()
                self.mode = arduplane.mode_name(msg.custom_mode)
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK":
            if msg.target_component not in (0, self.settings.component_id):  # a GCS's, on a shared link
                self.counters["acks_for_others"] += 1
                return None
            self._acks[msg.command] = msg.result
            answers = self.answers.get(msg.command)
            if answers is not None:
                answers.append(msg.result)
        elif kind == "SYSTEM_TIME":
            if msg.time_unix_usec:
                self._boot_to_swarm_s = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1e3
        elif kind == "ATTITUDE":
            # ATTITUDE's rates are body rates; the heading turns at the Euler yaw rate
            # psi-dot = (q sin(roll) + r cos(roll)) / cos(pitch), not at r (r = psi-dot cos(bank)
            # in a level coordinated turn)
            roll, pitch, q, r = msg.roll, msg.pitch, msg.pitchspeed, msg.yawspeed
            if all(map(math.isfinite, (roll, pitch, q, r))) and math.cos(pitch) > 1e-6:
                self._yaw_rate_rad_s = (q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch)
            else:
                self.counters["bad_attitude"] += 1
        elif kind == "GLOBAL_POSITION_INT":
            return self._telemetry(msg)
        return None

    def swarm_time_s(self, time_boot_ms: int) -> float:
        """Autopilot boot time on the swarm time base (UTC, or the SITLs' shared clock); only
        once ``has_swarm_time``."""
        return time_boot_ms / 1e3 + self._boot_to_swarm_s

    @property
    def has_swarm_time(self) -> bool:
        return self._boot_to_swarm_s is not None

    def _telemetry(self, msg) -> Telemetry | None:
        if self._boot_to_swarm_s is None:
            # no swarm time yet (ArduPilot's SYSTEM_TIME carries UTC once it has GPS time): a
            # position stamped with boot time would be judged against peers' UTC stamps
            self.counters["no_swarm_time"] += 1
            return None
        if msg.lat == 0 and msg.lon == 0:
            self.counters["no_position"] += 1
            return None
        east, north, up = geodetic_to_enu(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3, self.origin)
        v_north, v_east = msg.vx / 100.0, msg.vy / 100.0
        ground_speed = math.hypot(v_north, v_east)
        if ground_speed >= _SLOW_GROUND_SPEED_M_S:
            phi = math.atan2(v_north, v_east)  # course over ground, CCW from east
        elif msg.hdg != 65535:
            phi = float(heading_cw_from_north_to_phi(math.radians(msg.hdg / 100.0)))
        else:
            self.counters["no_heading"] += 1
            return None
        return Telemetry(
            time_s=self.swarm_time_s(msg.time_boot_ms),
            position_m=(float(east), float(north)),
            altitude_m=float(up),
            heading_rad=phi,
            turn_rate_rad_s=float(yaw_rate_to_turn_rate(self._yaw_rate_rad_s)),
            ground_speed_m_s=ground_speed,
            airspeed_m_s=ground_speed,
            mode=self.mode or "UNKNOWN",
            armed=self.armed,
        )

    # --- commands ----------------------------------------------------------------------

    def command(self, command: int, *params: float, use_int: bool = False) -> int:
        """COMMAND_LONG (or COMMAND_INT) with retries until COMMAND_ACK; returns MAV_RESULT."""
        s = self.settings
        for attempt in range(s.command_retries):
            if self.conn is None:  # dropped by poll() while waiting for an ACK
                raise AutopilotError(f"command {command}: no connection to {s.url}")
            self._acks.pop(command, None)
            self._send_command(command, params, use_int, attempt)
            deadline = time.monotonic() + s.command_timeout_s
            while time.monotonic() < deadline:
                self.poll(timeout_s=0.05)
                if command in self._acks:
                    return self._acks.pop(command)
        raise AutopilotError(f"no COMMAND_ACK for command {command} after {s.command_retries} tries")

    def _send_command(self, command: int, params, use_int: bool, confirmation: int = 0) -> None:
        s = self.settings
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            self.conn.mav.command_int_send(
                s.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_FRAME_GLOBAL, command,
                0, 0, p[0], p[1], p[2], p[3], int(p[4]), int(p[5]), p[6],
            )
        else:
            self.conn.mav.command_long_send(s.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, command, confirmation, *p)

    def send_requests(self, requests: tuple[CommandRequest, ...]) -> None:
        """Send each request once, without waiting: for the control loop, which must not stop
        for an answer. Their answers collect in ``answers`` as ``poll`` reads them; the answers
        of an earlier, identical send still count."""
        if self.conn is None:
            raise AutopilotError(f"commands: no connection to {self.settings.url}")
        for r in requests:
            self.answers[r.command] = []
        for r in requests:
            self._send_command(r.command, r.params, r.use_int)

    def outcome(self, requests: tuple[CommandRequest, ...]) -> tuple[bool, list[int]]:
        """(every request accepted, the refusals heard) since ``send_requests``."""
        refused, complete = [], True
        for command in {r.command for r in requests}:
            answers = self.answers.get(command, [])
            refused += [a for a in answers if a not in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS)]
            wanted = sum(r.command == command for r in requests)
            complete = complete and answers.count(mavlink.MAV_RESULT_ACCEPTED) >= wanted
        return complete and not refused, refused

    def forget(self, requests: tuple[CommandRequest, ...]) -> None:
        """Stop collecting the answers to these requests."""
        for r in requests:
            self.answers.pop(r.command, None)

    def _require(self, what: str, result: int) -> None:
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise AutopilotError(f"{what}: autopilot answered {result_name(result)}")

    def stream_requests(self) -> tuple[CommandRequest, ...]:
        """SET_MESSAGE_INTERVAL: position and attitude at the control rate, the clock at 1 Hz."""
        interval_us = 1e6 / self.settings.telemetry_rate_hz
        return tuple(
            CommandRequest(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval))
            for msg_id, interval in (
                (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, interval_us),
                (mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us),
                (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6),
            )
        )

    def request_streams(self) -> None:
        """Ask for the streams, one request at a time, each until it is accepted."""
        self._require_each(self.stream_requests())

    def _require_each(self, requests: tuple[CommandRequest, ...]) -> None:
        for r in requests:
            what = f"{command_name(r.command)} ({', '.join(f'{x:g}' for x in r.params)})"
            self._require(what, self.command(r.command, *r.params, use_int=r.use_int))

    def set_mode(self, name: str) -> None:
        number = arduplane.MODE_NUMBERS[name]
        self._require(
            f"DO_SET_MODE {name}",
            self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number),
        )
        self.mode = name  # accepted: in that mode now, not only from the next (1 Hz) heartbeat on

    def arm(self) -> None:
        self._require("ARM", self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1))

    def speed_and_altitude_requests(self, airspeed_m_s: float, altitude_m: float) -> tuple[CommandRequest, ...]:
        """GUIDED_CHANGE_SPEED (airspeed) and GUIDED_CHANGE_ALTITUDE (above the origin), as COMMAND_INT.

        ArduPlane forgets both at every mode change (its guided targets are reset on entering
        any mode), so they are asked for at every engagement, not once."""
        return (
            CommandRequest(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, (0, airspeed_m_s, 0), use_int=True),
            CommandRequest(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0, 0, 0, self.origin.alt_m + altitude_m),
                           use_int=True),
        )

    def hold_speed_and_altitude(self, airspeed_m_s: float, altitude_m: float) -> None:
        self._require_each(self.speed_and_altitude_requests(airspeed_m_s, altitude_m))

    def send_heartbeat(self, status: str) -> None:
        """HEARTBEAT as the aircraft's companion computer, ``status`` one of ``COMPANION_STATES``
        (MAVLink's heartbeat protocol: every component, 1 Hz; ground stations and routers see
        the agent by it)."""
        if self.conn is None:
            return
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                     COMPANION_STATES[status])
        self.counters["heartbeats_sent"] += 1

    def send_setpoint(self, setpoint: Setpoint, mode: str, time_boot_ms: int, lateral_accel_limit_m_s2: float) -> None:
        """Stream one setpoint: a bank (SET_ATTITUDE_TARGET) or a heading (GUIDED_CHANGE_HEADING)."""
        s = self.settings
        if self.conn is None:  # dropped by poll() in this very tick: the loop reconnects
            self.counters["setpoints_unsent"] += 1
            return
        if mode == "attitude":
            half = 0.5 * setpoint.bank_rad
            self.conn.mav.set_attitude_target_send(
                time_boot_ms & 0xFFFFFFFF, s.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, arduplane.ATTITUDE_TYPE_MASK,
                [math.cos(half), math.sin(half), 0.0, 0.0], 0.0, 0.0, 0.0, 0.0,
            )
        elif mode == "heading":
            heading_deg = math.degrees(setpoint.heading_cw_from_north_rad) % 360.0
            self.conn.mav.command_int_send(
                s.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_FRAME_GLOBAL,
                mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0,
                0, heading_deg, lateral_accel_limit_m_s2, 0, 0, 0, 0,
            )
        else:
            raise ValueError(f"setpoint mode must be one of {SETPOINT_MODES}, got {mode!r}")
        self.counters["setpoints"] += 1


def heading_setpoint_rad(phi_rad: float, turn_rate_rad_s: float, lookahead_s: float) -> float:
    """psi to ask for in heading mode: where omega would point the aircraft after the lookahead."""
    return float(phi_to_heading_cw_from_north(phi_rad + turn_rate_rad_s * lookahead_s))
