"""The real ArduPlane firmware (its SITL build) as a simulated aircraft: one process per aircraft,
started and stopped, and brought up from the ground to GUIDED in the air.

:class:`FirmwareSitl` runs one ``arduplane`` binary (ArduPilot's SITL board, ``--model plane``)
in a fresh temporary working directory (it writes ``eeprom.bin``, ``logs/`` and ``terrain/``
there; removed at :meth:`FirmwareSitl.stop`), output to a log file, in a process group of its
own. Instance ``I`` serves MAVLink on TCP 5760 + 10·I (SERIAL0) and binds 0.0.0.0; it blocks
at start until a client connects there, so :meth:`FirmwareSitl.connect` is the first thing to
do after :meth:`FirmwareSitl.start`, and it connects over loopback only.

:func:`bring_up` takes one aircraft, as a ground station would (system 255), from boot to
GUIDED at TKOFF_ALT with no RC: HEARTBEAT; streams asked with SET_MESSAGE_INTERVAL (at boot it sends
only HEARTBEAT and STATUSTEXT unasked); ready to arm (SYS_STATUS health has
MAV_SYS_STATUS_PREARM_CHECK, GPS_RAW_INT a 3D fix, EKF_STATUS_REPORT attitude, horizontal
velocity and absolute position); TAKEOFF (13); arm (COMPONENT_ARM_DISARM, ACCEPTED); climb to
TKOFF_ALT (read from the aircraft; 50 m by the firmware's default, plane.parm does not set
it); GUIDED (15). Each step is bounded in simulated time (the autopilot's ``time_boot_ms``) and
by a wall-clock cap; overrunning either raises :class:`BringUpTimeout` naming the step and
what was last seen.

Measured on this 2-core machine (ArduPlane 4.6.3, plane.parm, home 51.5,-0.1,50,0, one
instance, other test suites running beside it), wall / autopilot seconds per phase; the
autopilot's clock starts with its first timestamped message, so "ready" counts from boot:

=========  ===========  ===========  ===========
phase      speedup 1    speedup 5    speedup 10
=========  ===========  ===========  ===========
connect    0.05 / -     0.05 / -     0.05 / -
heartbeat  0.99 / -     0.16 / -     0.05 / -
streams    0.10 / -     0.03 / -     0.03 / -
ready      22.0 / 23.1  4.4 / 23.1   2.2 / 23.1
takeoff    0.02 / 0.0   0.01 / 0.0   0.01 / 0.0
arm        0.90 / 0.9   0.18 / 0.9   0.09 / 0.9
climb      7.8 / 7.9    1.6 / 7.9    0.8 / 7.9
guided     0.02 / 0.0   0.01 / 0.0   0.01 / 0.0
total      31.9 / 31.9  6.4 / 31.9   3.2 / 31.9
=========  ===========  ===========  ===========

Ready to arm: GPS 3D fix at ~10 s, UTC in SYSTEM_TIME with it, EKF3 using GPS at ~20.5 s,
PREARM_CHECK at ~23 s of autopilot time. TKOFF_ALT read back 50 m; the climb to 95 % of it
takes ~8 s (level-off from 18 m); in GUIDED it then rises to ~55 m. One instance in GUIDED
flight used 7.6 % of a core at speedup 1, 13 % at 5 and 21 % at 10 (each held its speed-up).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported (MAVLink 2 framing)
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

BASE_PORT = 5760  # SERIAL0 of instance 0; instance I adds 10·I
DEFAULTS_NAME = "plane.parm"  # the model's defaults, looked for beside the binary
SITL_ENV = "ARDUPLANE_SITL"  # the firmware's path where no --arduplane is given
DEFAULTS_ENV = "ARDUPLANE_DEFAULTS"  # its model's defaults where they are not beside it
GCS_SYSTEM = 255  # a ground station's system id (SYSID_MYGCS)
GCS_COMPONENT = mavlink.MAV_COMP_ID_MISSIONPLANNER
WHAT_TO_GIVE = (f"give --arduplane PATH or set {SITL_ENV} to an ArduPlane 4.6.x SITL executable, as ArduPilot's "
                "own SITL documentation describes")
DEFAULTS_TO_GIVE = f"put the model's {DEFAULTS_NAME} beside the executable or set {DEFAULTS_ENV} to its path"

TAKEOFF = mavlink.PLANE_MODE_TAKEOFF  # 13
GUIDED = mavlink.PLANE_MODE_GUIDED  # 15

#: What the bring-up asks to be sent, in Hz of the autopilot's time.
BRING_UP_STREAMS: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
}
EKF_READY = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_ABS
             | mavlink.EKF_POS_VERT_ABS)


class FirmwareError(RuntimeError):
    """The firmware could not be run or brought up."""


class FirmwareNotFound(FirmwareError):
    """No executable firmware, or no defaults file for it, at the path given."""

    def __init__(self, path: Path, problem: str, remedy: str = WHAT_TO_GIVE) -> None:
        self.path = path
        super().__init__(f"ArduPlane SITL {problem}: {path}; {remedy}")


class FirmwareExited(FirmwareError):
    """The firmware process exited before it was stopped; the message ends with its log."""


class BringUpTimeout(FirmwareError):
    """A bring-up step did not finish within its bound."""

    def __init__(self, step: str, waited: str, last_seen: str) -> None:
        self.step = step
        self.last_seen = last_seen
        super().__init__(f"bring-up step {step!r} timed out after {waited}; last seen: {last_seen}")


class ParameterNotSet(FirmwareError):
    """A PARAM_SET the aircraft answered with another value."""

    def __init__(self, name: str, wanted: float, got: float) -> None:
        self.name, self.wanted, self.got = name, wanted, got
        super().__init__(f"bring-up: parameter {name} set to {wanted:g}, the aircraft holds {got:g}")


class BringUpRefused(FirmwareError):
    """The aircraft answered a bring-up command with something other than ACCEPTED."""

    def __init__(self, step: str, command: int, result: int) -> None:
        self.step = step
        self.result = result
        name = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else str(result)
        super().__init__(f"bring-up step {step!r}: command {command} answered {name}")


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    heading_deg: float = 0.0

    def arg(self) -> str:
        return f"{self.lat_deg},{self.lon_deg},{self.alt_m},{self.heading_deg}"


@dataclass(frozen=True)
class FirmwareOptions:
    """One aircraft's firmware command line."""

    binary: Path
    instance: int = 0  # MAVLink on TCP 5760 + 10·instance
    speedup: float = 1.0
    home: Home = Home(51.5, -0.1, 50.0, 0.0)
    sysid: int | None = None  # SYSID_THISMAV; None: the firmware's (1)
    defaults: Path | None = None  # None: $ARDUPLANE_DEFAULTS, else plane.parm beside the binary
    wipe: bool = True  # -w: start from the defaults, not from a stored eeprom
    model: str = "plane"
    start_time_unix_s: int | None = None  # --start-time: UTC at boot (None: the wall clock at boot)

    @property
    def port(self) -> int:
        """SERIAL0: the ground station's link (and the one the firmware waits for at start)."""
        return BASE_PORT + 10 * self.instance

    @property
    def companion_port(self) -> int:
        """SERIAL1: the companion computer's link (MAVLink 2 with SERIAL1_PROTOCOL = 2)."""
        return BASE_PORT + 2 + 10 * self.instance

    def defaults_path(self) -> Path:
        if self.defaults is not None:
            return Path(self.defaults)
        return Path(os.environ.get(DEFAULTS_ENV) or Path(self.binary).parent / DEFAULTS_NAME)

    def command(self) -> list[str]:
        cmd = [str(Path(self.binary).resolve()), "--model", self.model, "--speedup", f"{self.speedup:g}",
               "--defaults", str(self.defaults_path().resolve()), f"-I{self.instance}",
               "--home", self.home.arg()]
        if self.sysid is not None:
            cmd += ["--sysid", str(self.sysid)]
        if self.start_time_unix_s is not None:
            cmd += ["--start-time", str(int(self.start_time_unix_s))]
        if self.wipe:
            cmd.append("-w")
        # no -P NAME=VALUE: 4.6.3 logs "Set parameter" and then loads the defaults over it
        # (measured); parameters are set over MAVLink by bring_up
        return cmd


def instance_free(instance: int) -> bool:
    """Whether instance ``instance``'s TCP ports (SERIAL0..2: 5760, 5762, 5763 + 10·I) can be bound."""
    for port in (BASE_PORT + 10 * instance + k for k in (0, 2, 3)):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                return False
    return True


def free_instance(first: int = 0, last: int = 99) -> int:
    """The lowest instance number in ``first..last`` whose ports are free now (another process
    may take them before the firmware does)."""
    for instance in range(first, last + 1):
        if instance_free(instance):
            return instance
    raise FirmwareError(f"no free ArduPlane SITL instance in {first}..{last} (ports 5760 + 10·I)")


def check_binary(path: Path) -> Path:
    """``path`` if it is an executable file, else :class:`FirmwareNotFound`."""
    path = Path(path)
    if not path.exists():
        raise FirmwareNotFound(path, "firmware not found")
    if not path.is_file():
        raise FirmwareNotFound(path, "firmware is not a file")
    if not os.access(path, os.X_OK):
        raise FirmwareNotFound(path, "firmware is not executable")
    return path


def check_firmware(options: FirmwareOptions) -> FirmwareOptions:
    """``options`` if its executable runs and its defaults file is there, else
    :class:`FirmwareNotFound` naming the path."""
    check_binary(options.binary)
    if not options.defaults_path().is_file():
        raise FirmwareNotFound(options.defaults_path(), "defaults file not found", DEFAULTS_TO_GIVE)
    return options


class FirmwareSitl:
    """One firmware process: :meth:`start`, :meth:`connect`, :meth:`stop` (also as a context
    manager). Its log (standard output and error) is kept after the stop. ``workdir``: a
    directory to run in, kept after the stop: its ``eeprom.bin`` keeps the parameters and the
    signing key for a start with ``wipe=False`` (``-w`` wipes both); None: a temporary one."""

    def __init__(self, options: FirmwareOptions, log_path: Path | None = None, workdir: Path | None = None) -> None:
        self.options = options
        self.log_path = Path(log_path) if log_path is not None else None
        self.workdir: Path | None = Path(workdir) if workdir is not None else None
        self._own_workdir = workdir is None
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.options.port}"

    def start(self) -> "FirmwareSitl":
        check_firmware(self.options)
        if self._own_workdir:
            self.workdir = Path(tempfile.mkdtemp(prefix=f"arduplane-{self.options.instance}-"))
        if self.log_path is None:
            self.log_path = self.workdir.with_name(self.workdir.name + ".log")
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(self.options.command(), cwd=self.workdir, stdin=subprocess.DEVNULL,
                                         stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_tail(self, n: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except (OSError, AttributeError):
            return "(no log)"

    def _exited(self) -> FirmwareExited:
        return FirmwareExited(f"ArduPlane SITL instance {self.options.instance} exited with status "
                              f"{self.proc.returncode}; its log ({self.log_path}) ends:\n{self.log_tail()}")

    def connect(self, timeout_s: float = 30.0, **kwargs) -> mavutil.mavfile:
        """A pymavlink connection to SERIAL0 over loopback, as a ground station (system 255),
        retried until the firmware listens (within ``timeout_s`` wall seconds)."""
        kwargs = {"source_system": GCS_SYSTEM, "source_component": GCS_COMPONENT, **kwargs}
        deadline = time.monotonic() + timeout_s
        while True:
            if not self.alive():
                raise self._exited()
            try:
                return mavutil.mavlink_connection(self.url, retries=0, **kwargs)
            except OSError as e:
                if time.monotonic() > deadline:
                    raise FirmwareError(f"ArduPlane SITL not listening on {self.url} after {timeout_s} s: {e}") from e
                time.sleep(0.05)

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGTERM the process group, SIGKILL it after ``timeout_s``; remove a temporary working directory."""
        try:
            if self.proc is not None and self.proc.returncode is None:
                for sig in (signal.SIGTERM, signal.SIGKILL):
                    try:
                        os.killpg(self.proc.pid, sig)
                    except ProcessLookupError:
                        break
                    try:
                        self.proc.wait(timeout=timeout_s)
                        break
                    except subprocess.TimeoutExpired:
                        continue
                self.proc.wait(timeout=timeout_s)
            if self.proc is not None:
                try:  # children left in the group after the leader went
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        finally:
            if self.workdir is not None and self._own_workdir:
                shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> "FirmwareSitl":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# --- bring-up -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Phase:
    name: str
    wall_s: float
    sim_s: float | None  # None before the first timestamped message


@dataclass
class BringUp:
    """What the bring-up saw: the phases' durations and the aircraft's last messages."""

    sysid: int
    phases: list[Phase] = field(default_factory=list)
    last: dict[str, object] = field(default_factory=dict)  # message type -> last one
    statustexts: list[str] = field(default_factory=list)
    takeoff_alt_m: float | None = None
    sim_ms: int = 0
    #: autopilot time (ms since boot) of the first: ``system_time`` (SYSTEM_TIME), ``gps_3d_fix``,
    #: ``utc`` (SYSTEM_TIME with time_unix_usec), ``ekf`` (EKF_READY flags), ``prearm`` (the
    #: PREARM_CHECK health bit)
    first_ms: dict[str, int] = field(default_factory=dict)

    def phase(self, name: str) -> Phase:
        return next(p for p in self.phases if p.name == name)


@dataclass(frozen=True)
class StepBounds:
    """Per step: simulated seconds (autopilot time) and a wall-clock cap."""

    heartbeat_wall_s: float = 30.0
    ready_sim_s: float = 90.0
    command_sim_s: float = 5.0
    climb_sim_s: float = 90.0
    wall_cap_s: float = 120.0


class _Watch:
    """Reads the connection, keeps the last of each message and the autopilot's time."""

    def __init__(self, conn, state: BringUp, proc: FirmwareSitl | None) -> None:
        self.conn, self.state, self.proc = conn, state, proc

    def _recv(self):
        m = self.conn.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.state.sysid:
            return None
        t = getattr(m, "time_boot_ms", None)
        if t is not None:
            self.state.sim_ms = max(self.state.sim_ms, t)
        kind = m.get_type()
        if kind == "STATUSTEXT":
            self.state.statustexts.append(m.text)
        self.state.last[kind] = m
        first = self.state.first_ms
        for event, happened in (
                ("system_time", kind == "SYSTEM_TIME"),
                ("gps_3d_fix", kind == "GPS_RAW_INT" and m.fix_type >= mavlink.GPS_FIX_TYPE_3D_FIX),
                ("utc", kind == "SYSTEM_TIME" and m.time_unix_usec != 0),
                ("ekf", kind == "EKF_STATUS_REPORT" and m.flags & EKF_READY == EKF_READY),
                ("prearm", kind == "SYS_STATUS"
                 and m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)):
            if happened and event not in first:
                first[event] = self.state.sim_ms
        return m

    def until(self, step: str, done: Callable[[object], bool], sim_s: float | None, wall_s: float,
              seen: Callable[[], str]):
        """The first message for which ``done`` holds, within ``sim_s`` of autopilot time (None:
        no bound but the wall) and ``wall_s`` of wall time."""
        sim_start = self.state.sim_ms or None  # unknown until the first timestamped message

        def out_of_wall_time() -> BringUpTimeout:
            waited = (self.state.sim_ms - (sim_start or self.state.sim_ms)) / 1000.0
            return BringUpTimeout(step, f"{wall_s:g} s of wall time ({waited:.1f} s of autopilot time)", seen())

        for m in self.received(self._recv, wall_s, out_of_wall_time):
            if m is not None and done(m):
                return m
            if sim_start is None:
                sim_start = self.state.sim_ms or None
            elif sim_s is not None and (self.state.sim_ms - sim_start) / 1000.0 > sim_s:
                raise BringUpTimeout(step, f"{sim_s:g} s of autopilot time", seen())

    def received(self, receive: Callable[[], object], wall_s: float, out_of_wall_time: Callable[[], Exception]):
        """What ``receive()`` gives (None: nothing within its timeout), one at a time, for up to
        ``wall_s`` of wall time, then ``out_of_wall_time()`` raised; the process's exit is raised
        as soon as it is seen."""
        wall_end = time.monotonic() + wall_s
        while True:
            if self.proc is not None and not self.proc.alive():
                raise self.proc._exited()
            yield receive()
            if time.monotonic() > wall_end:
                raise out_of_wall_time()


def _describe(state: BringUp, *types: str) -> str:
    parts = []
    for t in types:
        m = state.last.get(t)
        parts.append(f"{t} {m.to_dict() if m is not None else 'none'}")
    if state.statustexts:
        parts.append(f"last STATUSTEXT {state.statustexts[-1]!r}")
    parts.append(f"autopilot time {state.sim_ms / 1000.0:.1f} s")
    return "; ".join(parts)


def ready_to_arm(state: BringUp) -> bool:
    """Pre-arm checks pass, the GPS has a 3D fix and the EKF has attitude, velocity and position."""
    sys_status, gps, ekf = (state.last.get(t) for t in ("SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT"))
    return (sys_status is not None and bool(sys_status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
            and gps is not None and gps.fix_type >= mavlink.GPS_FIX_TYPE_3D_FIX
            and ekf is not None and ekf.flags & EKF_READY == EKF_READY)


def _command(conn, watch: _Watch, state: BringUp, step: str, command: int, params, bounds: StepBounds) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(state.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, command, 0, *p)
    ack = watch.until(step, lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                      bounds.command_sim_s, bounds.wall_cap_s, lambda: _describe(state, "HEARTBEAT", "COMMAND_ACK"))
    if ack.result != mavlink.MAV_RESULT_ACCEPTED:
        raise BringUpRefused(step, command, ack.result)


def set_param(conn, watch: _Watch, state: BringUp, name: str, value: float, bounds: StepBounds) -> None:
    """PARAM_SET, its PARAM_VALUE the answer (ParameterNotSet if it holds another value)."""
    conn.mav.param_set_send(state.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, name.encode(), value,
                            mavlink.MAV_PARAM_TYPE_REAL32)
    m = watch.until(f"set {name}", lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name,
                    bounds.command_sim_s, bounds.wall_cap_s, lambda: _describe(state, "HEARTBEAT"))
    if abs(m.param_value - value) > 1e-3 * max(1.0, abs(value)):
        raise ParameterNotSet(name, value, m.param_value)


def param_value(conn, watch: _Watch, state: BringUp, name: str, bounds: StepBounds) -> float:
    conn.mav.param_request_read_send(state.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, name.encode(), -1)
    m = watch.until(f"read {name}", lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name,
                    bounds.command_sim_s, bounds.wall_cap_s, lambda: _describe(state, "HEARTBEAT"))
    return float(m.param_value)


def bring_up(conn, *, sysid: int | None = None, process: FirmwareSitl | None = None,
             streams: Mapping[int, float] = BRING_UP_STREAMS, bounds: StepBounds = StepBounds(),
             climb_fraction: float = 0.95, params: Mapping[str, float] | None = None) -> BringUp:
    """Take the aircraft behind ``conn`` (a ground station's connection) from boot to GUIDED at
    TKOFF_ALT. ``sysid``: the autopilot's (None: the first HEARTBEAT's); ``process``: watched so
    that its death is reported at once; ``params`` are set (PARAM_SET, each read back) before
    anything flies. The climb is done at ``climb_fraction`` of TKOFF_ALT above home. Returns the
    phases' durations and the last messages seen."""
    state = BringUp(sysid=sysid if sysid is not None else 0)
    watch = _Watch(conn, state, process)
    wall0 = time.monotonic()
    mark = [wall0, None]

    def phase(name: str) -> None:
        now = time.monotonic()
        sim = state.sim_ms / 1000.0 if state.sim_ms else None
        sim_d = None if sim is None else sim - (mark[1] or 0.0)
        state.phases.append(Phase(name, now - mark[0], sim_d))
        mark[0], mark[1] = now, sim

    def autopilot_heartbeat(m) -> bool:
        ok = (m.get_type() == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
              and m.type != mavlink.MAV_TYPE_GCS)
        return ok

    def commanded(step: str, command: int, params, done: Callable[[object], object]) -> None:
        """``command`` sent and accepted, then the autopilot's HEARTBEAT for which ``done`` holds."""
        _command(conn, watch, state, step, command, params, bounds)
        watch.until(step, lambda m: autopilot_heartbeat(m) and done(m), bounds.command_sim_s, bounds.wall_cap_s,
                    lambda: _describe(state, "HEARTBEAT"))

    def set_mode(step: str, mode: int) -> None:
        commanded(step, mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode),
                  lambda m: m.custom_mode == mode)

    if sysid is None:  # learn it from the first heartbeat, of any system
        def any_heartbeat():
            return conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)

        def no_heartbeat() -> BringUpTimeout:
            return BringUpTimeout("heartbeat", f"{bounds.heartbeat_wall_s:g} s of wall time", "no HEARTBEAT")

        for m in watch.received(any_heartbeat, bounds.heartbeat_wall_s, no_heartbeat):
            if m is not None and autopilot_heartbeat(m):
                state.sysid = m.get_srcSystem()
                state.last["HEARTBEAT"] = m
                break
    else:
        watch.until("heartbeat", autopilot_heartbeat, None, bounds.heartbeat_wall_s, lambda: "no HEARTBEAT")
    phase("heartbeat")

    for msg_id, hz in streams.items():
        _command(conn, watch, state, f"stream {msg_id}", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                 (msg_id, 1e6 / hz), bounds)
    for name, value in (params or {}).items():
        set_param(conn, watch, state, name, value, bounds)
    phase("streams")

    watch.until("ready to arm", lambda m: ready_to_arm(state), bounds.ready_sim_s, bounds.wall_cap_s,
                lambda: _describe(state, "SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT"))
    state.takeoff_alt_m = param_value(conn, watch, state, "TKOFF_ALT", bounds)
    phase("ready")

    set_mode("TAKEOFF", TAKEOFF)
    phase("takeoff")

    commanded("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,),
              lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    phase("arm")

    target_mm = climb_fraction * state.takeoff_alt_m * 1000.0
    watch.until("climb", lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt >= target_mm,
                bounds.climb_sim_s, bounds.wall_cap_s, lambda: _describe(state, "HEARTBEAT", "GLOBAL_POSITION_INT"))
    phase("climb")

    set_mode("GUIDED", GUIDED)
    phase("guided")
    return state
