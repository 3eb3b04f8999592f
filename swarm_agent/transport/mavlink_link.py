"""The MAVLink session with the autopilot: connection, reading, sending, answers, retries, counters.

What each message means is ``mavlink_codec``'s (pure functions); what one autopilot wants said
(its modes, its setpoints) is its module's in ``swarm_agent/autopilots``, a subclass of
``AutopilotLink``. The agent speaks as the aircraft's companion computer (same system id as
the autopilot, component MAV_COMP_ID_ONBOARD_COMPUTER).

Every new connection forgets the time base (SYSTEM_TIME's offset): the autopilot behind it may
have rebooted, so there is no telemetry until its next SYSTEM_TIME with UTC.

A position's yaw rate is the ATTITUDE's of the same instant (by ``time_boot_ms``), not the last
ATTITUDE read: a step's position may come before its attitude (our SITL sends it so), and one
poll may read several steps. Positions are paired once everything waiting has been read.
"""

from __future__ import annotations

import abc
import contextlib
import hashlib
import logging
import math
import select
import socket
import time
from collections import Counter, deque
from collections.abc import Iterator
from dataclasses import dataclass

from swarm_agent.transport import mavlink_codec as codec

from pymavlink import mavutil  # noqa: E402  (after the codec, which selects MAVLink 2)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarm_agent.autopilots.base import (  # noqa: E402
    Answer,
    AutopilotError,
    AutopilotStatus,
    CommandRequest,
    CompanionStatus,
    ErrorKind,
    GuidedTarget,
    OperatorCommand,
)
from swarm_agent.core.frames import GeoOrigin  # noqa: E402
from swarm_agent.messages import Setpoint, Telemetry, TrafficReport  # noqa: E402

log = logging.getLogger(__name__)

ATTITUDE_HISTORY = 32  # the ATTITUDEs kept to pair positions with (1.6 s at 20 Hz)
READ_CHUNK = 65536  # bytes a read takes at most: about 1,800 telemetry messages
MAX_READS_PER_POLL = 16  # 1 MiB: what one poll takes at most before the loop goes on

SIGNATURE_FAULTS = {
    "unsigned": "not signed, while we sign (the autopilot has no key: set it up with swarm-agent setup-signing)",
    "other key": "signed with another key than ours",
    "stale": "signed with our key, but its timestamps are more than a minute behind ours or go back (an "
             "autopilot without GPS time yet, its clock where it last saved it)",
}


def signature_fault(frame: bytes, key: bytes) -> str:
    """Why pymavlink refused ``frame`` as badly signed when signing with ``key`` (SIGNATURE_FAULTS)."""
    if frame[0] != mavlink.PROTOCOL_MARKER_V2 or not frame[2] & mavlink.MAVLINK_IFLAG_SIGNED:
        return "unsigned"
    return "stale" if hashlib.sha256(key + bytes(frame[:-6])).digest()[:6] == bytes(frame[-6:]) else "other key"


@dataclass(frozen=True)
class AutopilotSettings:
    url: str  # pymavlink URL, e.g. tcp:127.0.0.1:5760 or udpin:0.0.0.0:14551
    system_id: int  # the autopilot's MAVLink system id
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    telemetry_rate_hz: float = 20.0
    heartbeat_timeout_s: float = 3.0  # wall time without a heartbeat = link lost
    command_timeout_s: float = 1.5
    command_retries: int = 3
    signing_key: bytes | None = None  # 32-byte MAVLink 2 signing key: signed on the way out, required on the way in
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


class AutopilotLink(abc.ABC):
    """One autopilot over one MAVLink connection; a subclass per autopilot says what its
    HEARTBEAT means and how it takes a setpoint (``swarm_agent.autopilots``)."""

    def __init__(self, settings: AutopilotSettings, origin: GeoOrigin):
        self.settings = settings
        self.origin = origin
        self.conn = None
        self.counters: Counter[str] = Counter()
        self.status: AutopilotStatus | None = None  # as the last heartbeat said
        self.last_heartbeat_wall_s: float | None = None
        self._boot_to_swarm_s: float | None = None  # SYSTEM_TIME: unix - boot
        self._attitudes: deque[tuple[int, float]] = deque(maxlen=ATTITUDE_HISTORY)  # (time_boot_ms, psi-dot)
        self._acks: dict[int, int] = {}
        self._params: dict[str, float] = {}  # PARAM_VALUEs heard, by name
        self._mission: dict[object, object] = {}  # "count", item seq -> MISSION_ITEM_INT, "ack" -> result
        self.answers: dict[int, list[int]] = {}  # MAV_RESULTs per command sent by send_requests
        self.guided_target: GuidedTarget | None = None  # the last POSITION_TARGET_GLOBAL_INT
        self.wind_en_m_s: tuple[float, float] = (0.0, 0.0)  # the last WIND (none heard: calm)
        self._operator_commands: list[OperatorCommand] = []
        self._traffic: list[TrafficReport] = []
        self._last_position_swarm_s: float | None = None  # when ADS-B reports, which carry no time, are stamped
        self.signature_fault: str | None = None  # why the last frame failed our key (SIGNATURE_FAULTS)

    @abc.abstractmethod
    def heartbeat_status(self, heartbeat) -> AutopilotStatus:
        """What the autopilot's HEARTBEAT says: mode, GUIDED or not, armed."""

    @abc.abstractmethod
    def setpoint_message(self, setpoint: Setpoint):
        """The MAVLink message that carries ``setpoint`` to this autopilot."""

    @property
    def url(self) -> str:
        return self.settings.url

    @property
    def command_timeout_s(self) -> float:
        return self.settings.command_timeout_s

    @property
    def mode_name(self) -> str | None:
        return self.status.mode_name if self.status else None

    @property
    def armed(self) -> bool:
        return self.status is not None and self.status.armed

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
            raise AutopilotError(ErrorKind.NO_LINK, f"cannot open {s.url}: {exc}") from exc
        if hasattr(conn, "do_connect"):  # TCP: the reconnections pymavlink makes on its own
            connect = conn.do_connect

            def bounded_connect():
                with _socket_timeout(s.connect_timeout_s):
                    connect()
                self._forget_boot_time()  # as below: perhaps a rebooted autopilot

            conn.do_connect = bounded_connect
        self.conn = conn
        self._forget_boot_time()  # the autopilot behind a new connection may have rebooted
        if s.signing_key is not None:
            self.conn.setup_signing(s.signing_key, sign_outgoing=True)

    def selectable(self):
        """The connection's socket, for a process that waits on several links at once (None: no
        connection). A reconnection, ours or pymavlink's, replaces it with a new one."""
        port = getattr(self.conn, "port", None)
        return port if port is not None and port.fileno() >= 0 else None

    def _forget_boot_time(self) -> None:
        """Forget what is stamped with the autopilot's boot time: its offset, its attitudes and
        the time of its last position (ADS-B reports' stamp)."""
        self._boot_to_swarm_s = None
        self._attitudes.clear()
        self._last_position_swarm_s = None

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
        """Until the first heartbeat; AutopilotError BAD_SIGNATURE if what came instead failed our
        signing key (signed with another key, or not signed), NO_LINK if nothing came."""
        deadline = time.monotonic() + timeout_s
        refused = self.counters["bad_signature"]
        while time.monotonic() < deadline:
            self.poll(timeout_s=min(0.2, max(0.0, deadline - time.monotonic())))
            if self.last_heartbeat_wall_s is not None:
                return
        where = f"system {self.settings.system_id} on {self.settings.url}"
        refused = self.counters["bad_signature"] - refused
        if refused:
            raise AutopilotError(ErrorKind.BAD_SIGNATURE, f"no heartbeat from {where} within {timeout_s:g} s: "
                                 f"{refused} frames refused, the last {SIGNATURE_FAULTS[self.signature_fault]}")
        raise AutopilotError(ErrorKind.NO_LINK, f"no heartbeat from {where} within {timeout_s:g} s")

    # --- receiving ---------------------------------------------------------------------

    def poll(self, timeout_s: float = 0.0) -> list[Telemetry]:
        """Read everything waiting (blocking up to ``timeout_s`` for the first message), then
        make each position read into telemetry, with the yaw rate of its own instant."""
        positions = []
        if self.conn is None:
            # no link: wait as if nothing arrived, so that the loop keeps its pace instead of
            # spinning (under SCHED_FIFO a spinning loop would starve its core) while it retries
            if timeout_s > 0:
                time.sleep(timeout_s)
            return []
        try:
            for msg in self.read_messages(timeout_s):
                position = self._handle(msg)
                if position is not None:
                    positions.append(position)
        except OSError as exc:
            # the autopilot went away and pymavlink's own reconnection was refused: drop the
            # connection; no heartbeat means link lost, and the agent's loop reconnects
            log.warning("autopilot link %s failed: %s", self.settings.url, exc)
            self.counters["link_errors"] += 1
            self.close()
        out = (self._telemetry(*p) for p in positions)
        return [t for t in out if t is not None]

    def read_messages(self, timeout_s: float) -> Iterator:
        """Every message waiting, waiting up to ``timeout_s`` for the first bytes, a read at a time.

        pymavlink's own ``recv_match`` reads each message's bytes in turn (a system call for its
        header, one for the rest) and posts each into its tables, which nothing here reads;
        here each read takes everything waiting, up to READ_CHUNK bytes, until nothing is left,
        and pymavlink's parser (CRC, signature checks) splits it into messages
        (benchmarks/bench_receive.py). Each read's messages are handed on before the next read:
        a parsed message takes about 640 bytes where it came in 30, so a flood held whole (a
        poll's 1 MiB, some 35,000 messages) would take over 20 MB at once."""
        conn = self.conn
        if timeout_s > 0:
            sock = self.selectable()
            if sock is None:
                conn.select(timeout_s)
            elif not select.select([sock], [], [], timeout_s)[0]:
                return
        for _ in range(MAX_READS_PER_POLL):  # a flood waits for the next poll, the loop goes on
            data = conn.recv(READ_CHUNK)
            if not data:  # b"" (or "" from pymavlink's UDP): drained
                break
            if conn.first_byte:
                conn.auto_mavlink_version(data)
            yield from conn.mav.parse_buffer(data) or ()

    def _telemetry(self, position, boot_to_swarm: float | None, status: AutopilotStatus | None) -> Telemetry | None:
        """A GLOBAL_POSITION_INT, with the time base and heartbeat of when it was read and the
        yaw rate at its ``time_boot_ms`` -> Telemetry (None, counted, when it gives none)."""
        paired = codec.yaw_rate_at(self._attitudes, position.time_boot_ms)
        if paired is None:
            self.counters["no_attitude"] += 1
            yaw_rate = 0.0
        else:
            yaw_rate, distance_ms = paired
            if distance_ms > 500.0 / self.settings.telemetry_rate_hz:  # no ATTITUDE within half a period
                self.counters["attitude_far_from_position"] += 1
        try:
            telemetry = codec.telemetry(position, self.origin, boot_to_swarm, yaw_rate, status, self.wind_en_m_s)
        except codec.NoTelemetry as dropped:
            self.counters[dropped.reason] += 1
            return None
        self._last_position_swarm_s = telemetry.swarm_time_s
        return telemetry

    # the autopilot's messages that the link takes in, by type, and the method that takes each
    # (GLOBAL_POSITION_INT is _handle's answer)
    _TAKE = {
        "HEARTBEAT": "_take_heartbeat",
        "COMMAND_ACK": "_take_ack",
        "PARAM_VALUE": "_take_param_value",
        "MISSION_COUNT": "_take_mission_answer",
        "MISSION_ITEM_INT": "_take_mission_answer",
        "MISSION_ACK": "_take_mission_answer",
        "SYSTEM_TIME": "_take_system_time",
        "ATTITUDE": "_take_attitude",
        "WIND": "_take_wind",
        "POSITION_TARGET_GLOBAL_INT": "_take_guided_target",
        "ADSB_VEHICLE": "_take_traffic",
    }

    def _handle(self, msg):
        """Take in one message; a GLOBAL_POSITION_INT comes back (with the time base and status
        of now) for ``_telemetry``, once the ATTITUDE of its instant may have been read too."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._count_bad_data(msg)
            return None
        if kind == "COMMAND_LONG":  # from a ground station (its own system id), routed to us
            self._take_operator_command(msg)
            return None
        if msg.get_srcSystem() != self.settings.system_id:
            self.counters["other_system"] += 1
            return None
        if kind == "GLOBAL_POSITION_INT":
            return msg, self._boot_to_swarm_s, self.status
        take = self._TAKE.get(kind)
        if take is not None:
            getattr(self, take)(msg)
        return None

    def _count_bad_data(self, msg) -> None:
        """A frame pymavlink refused: one that failed our signing key (and why), or garbage."""
        if msg.reason == "Invalid signature" and self.settings.signing_key is not None:
            self.counters["bad_signature"] += 1
            self.signature_fault = signature_fault(msg.data, self.settings.signing_key)
        else:
            self.counters["bad_data"] += 1

    def _take_operator_command(self, msg) -> None:
        """A COMMAND_LONG for the agent, kept for the loop; one for someone else, counted."""
        command = codec.operator_command(msg, self.settings.system_id, self.settings.component_id)
        if command is None:
            self.counters["commands_for_others"] += 1
        else:
            self._operator_commands.append(command)

    def _take_heartbeat(self, msg) -> None:
        """The autopilot's own HEARTBEAT: the link is alive, and what it says of the mode."""
        if codec.is_autopilot_heartbeat(msg):
            self.last_heartbeat_wall_s = time.monotonic()
            self.status = self.heartbeat_status(msg)

    def _take_ack(self, msg) -> None:
        """A COMMAND_ACK for us: the command's result, and one more answer to a request sent
        without waiting; one for a ground station on a shared link, counted."""
        if not codec.ack_is_for(msg, self.settings.component_id):
            self.counters["acks_for_others"] += 1
            return
        self._acks[msg.command] = msg.result
        answers = self.answers.get(msg.command)
        if answers is not None:
            answers.append(msg.result)

    def _take_param_value(self, msg) -> None:
        self._params[codec.param_name(msg)] = msg.param_value

    def _take_mission_answer(self, msg) -> None:
        """MISSION_COUNT, MISSION_ITEM_INT or MISSION_ACK of our mission download; another's, counted."""
        if not codec.is_mission_answer_for(msg, self.settings.component_id):
            self.counters["mission_for_others"] += 1
            return
        kind = msg.get_type()
        self._mission["count" if kind == "MISSION_COUNT" else "ack" if kind == "MISSION_ACK" else msg.seq] = msg

    def _take_system_time(self, msg) -> None:
        """The autopilot's UTC against its boot time: the time base of its positions."""
        offset = codec.boot_to_swarm_s(msg)
        if offset is not None:
            self._boot_to_swarm_s = offset

    def _take_attitude(self, msg) -> None:
        """The yaw rate at the ATTITUDE's instant, for the position of that instant."""
        yaw_rate = codec.euler_yaw_rate_rad_s(msg)
        if yaw_rate is None:
            self.counters["bad_attitude"] += 1
        else:
            self._add_attitude(msg.time_boot_ms, yaw_rate)

    def _take_wind(self, msg) -> None:
        wind = codec.wind_en_m_s(msg)
        if wind is not None and all(map(math.isfinite, wind)):
            self.wind_en_m_s = wind
        else:
            self.counters["bad_wind"] += 1

    def _take_guided_target(self, msg) -> None:
        """POSITION_TARGET_GLOBAL_INT: the GUIDED target point, unless older than the one held."""
        target = codec.guided_target(msg, self.origin, self._boot_to_swarm_s)
        if target is not None and (self.guided_target is None
                                   or target.swarm_time_s >= self.guided_target.swarm_time_s):
            self.guided_target = target

    def _take_traffic(self, msg) -> None:
        """ADSB_VEHICLE: a traffic report, stamped with the time of the last position read (the
        message has none of its own) less its time since last contact; or counted by reason."""
        if self._last_position_swarm_s is None:
            self.counters["traffic_before_own_time"] += 1
            return
        try:
            self._traffic.append(codec.traffic_report(msg, self.origin, self._last_position_swarm_s))
        except codec.NoTraffic as exc:
            self.counters[exc.reason] += 1

    def traffic_reports(self) -> list[TrafficReport]:
        out, self._traffic = self._traffic, []
        return out

    def operator_commands(self) -> list[OperatorCommand]:
        out, self._operator_commands = self._operator_commands, []
        return out

    def answer(self, command: OperatorCommand, answer: Answer) -> None:
        if self.conn is not None:
            self._send(codec.command_ack(command, answer))

    def _add_attitude(self, time_boot_ms: int, yaw_rate_rad_s: float) -> None:
        attitudes = self._attitudes
        if attitudes and time_boot_ms <= attitudes[-1][0]:
            if time_boot_ms == attitudes[-1][0]:
                attitudes.pop()  # the same instant again: the newer message wins
            else:  # boot time went back: the autopilot rebooted, its older times mean nothing
                attitudes.clear()
        attitudes.append((time_boot_ms, yaw_rate_rad_s))

    @property
    def has_swarm_time(self) -> bool:
        return self._boot_to_swarm_s is not None

    # --- sending -----------------------------------------------------------------------

    def _send(self, message) -> None:
        self.conn.mav.send(message)

    def _ask(self, what: str, message, answers: dict, key, answer_name: str, command: int | None = None,
             command_name: str | None = None, refusal_key=None):
        """Send ``message(try number)`` until ``answers`` holds ``key`` (``command_retries`` tries,
        ``command_timeout_s`` each, reading as it waits); the answer, taken out of ``answers``
        (or the one under ``refusal_key``, when that comes first)."""
        s = self.settings
        for attempt in range(s.command_retries):
            if self.conn is None:  # dropped by poll() while waiting for an answer
                raise AutopilotError(ErrorKind.NO_LINK, f"{what}: no connection to {s.url}", command, command_name)
            answers.pop(key, None)
            answers.pop(refusal_key, None)
            self._send(message(attempt))
            deadline = time.monotonic() + s.command_timeout_s
            while time.monotonic() < deadline:
                self.poll(timeout_s=0.05)
                if key in answers:
                    return answers.pop(key)
                if refusal_key in answers:
                    return answers.pop(refusal_key)
        raise AutopilotError(ErrorKind.TIMED_OUT, f"{what}: no {answer_name} after {s.command_retries} tries",
                             command, command_name)

    def command(self, request: CommandRequest) -> int:
        """Send until a COMMAND_ACK answers (COMMAND_LONG's confirmation counts the tries); its MAV_RESULT."""
        system_id = self.settings.system_id
        return self._ask(codec.describe(request),
                         lambda attempt: codec.command_message(request, system_id, confirmation=attempt),
                         self._acks, request.command, "COMMAND_ACK", request.command,
                         codec.command_name(request.command))

    def read_parameter(self, name: str) -> float:
        """PARAM_REQUEST_READ until its PARAM_VALUE comes."""
        message = codec.param_request_read(name, self.settings.system_id)
        return self._ask(f"parameter {name}", lambda _: message, self._params, name, "PARAM_VALUE")

    def download_mission(self) -> list:
        """The autopilot's mission, every item from 0 (``core.missions.MissionItem``): MISSION_REQUEST_LIST
        until MISSION_COUNT, MISSION_REQUEST_INT of each item until its MISSION_ITEM_INT (each
        retried as a command is), then MISSION_ACK. AutopilotError REFUSED when the autopilot answers
        a request with a MISSION_ACK, TIMED_OUT when it does not answer."""
        sysid = self.settings.system_id
        self._mission.clear()
        answer = self._ask("mission download", lambda _: codec.mission_request_list(sysid), self._mission, "count",
                           "MISSION_COUNT", refusal_key="ack")
        if answer.get_type() == "MISSION_ACK":
            raise AutopilotError(ErrorKind.REFUSED, f"mission download: autopilot answered "
                                 f"{codec.mission_result_name(answer.type)}")
        items = []
        for seq in range(answer.count):
            got = self._ask(f"mission item {seq}", lambda _: codec.mission_request_int(sysid, seq), self._mission, seq,
                            "MISSION_ITEM_INT", refusal_key="ack")
            if got.get_type() == "MISSION_ACK":
                raise AutopilotError(ErrorKind.REFUSED, f"mission item {seq} of {answer.count}: autopilot answered "
                                     f"{codec.mission_result_name(got.type)}")
            items.append(codec.mission_item(got))
        self._send(codec.mission_ack(sysid))
        self._mission.clear()
        return items

    def require(self, requests: tuple[CommandRequest, ...]) -> None:
        """Send one request at a time, each until it is accepted (AutopilotError otherwise)."""
        for r in requests:
            result = self.command(r)
            if not codec.accepted(result):
                raise AutopilotError(ErrorKind.REFUSED,
                                     f"{codec.describe(r)}: autopilot answered {codec.result_name(result)}",
                                     r.command, codec.command_name(r.command), result)

    def send_requests(self, requests: tuple[CommandRequest, ...]) -> None:
        """Send each request once, without waiting: for the control loop, which must not stop
        for an answer. Their answers collect in ``answers`` as ``poll`` reads them; the answers
        of an earlier, identical send still count."""
        if self.conn is None:
            raise AutopilotError(ErrorKind.NO_LINK,
                                 f"{', '.join(map(codec.describe, requests))}: no connection to {self.settings.url}")
        for r in requests:
            self.answers[r.command] = []
        for r in requests:
            self._send(codec.command_message(r, self.settings.system_id))

    def outcome(self, requests: tuple[CommandRequest, ...]) -> tuple[bool, list[str]]:
        """(every request accepted, the names of the refusals heard) since ``send_requests``."""
        refused, complete = [], True
        for command in {r.command for r in requests}:
            answers = self.answers.get(command, [])
            refused += codec.refusals(answers)
            wanted = sum(r.command == command for r in requests)
            complete = complete and sum(map(codec.accepted, answers)) >= wanted
        return complete and not refused, [codec.result_name(r) for r in refused]

    def forget(self, requests: tuple[CommandRequest, ...]) -> None:
        """Stop collecting the answers to these requests."""
        for r in requests:
            self.answers.pop(r.command, None)

    def stream_requests(self) -> tuple[CommandRequest, ...]:
        return codec.stream_requests(self.settings.telemetry_rate_hz)

    def request_streams(self) -> None:
        """Ask for the streams, one request at a time, each until it is accepted."""
        self.require(self.stream_requests())

    def arm(self) -> None:
        self.require((CommandRequest(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),))

    def send_heartbeat(self, status: CompanionStatus) -> None:
        if self.conn is None:
            return
        self._send(codec.companion_heartbeat(status))
        self.counters["heartbeats_sent"] += 1

    def send_alert(self, text: str) -> None:
        if self.conn is None:
            return
        self._send(codec.alert_text(text))
        self.counters["alerts_sent"] += 1

    def send_setpoint(self, setpoint: Setpoint) -> None:
        """Stream one setpoint, without waiting for an answer."""
        if self.conn is None:  # dropped by poll() in this very tick: the loop reconnects
            self.counters["setpoints_unsent"] += 1
            return
        self._send(self.setpoint_message(setpoint))
        self.counters["setpoints"] += 1
