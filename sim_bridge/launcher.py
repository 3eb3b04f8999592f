"""Multi-process swarm runs: one SITL and one agent process per aircraft, recorded and reported.

The launcher starts every process with ``subprocess`` (never a fork of a process holding a Zenoh
session), gives all SITLs one start epoch so that they share a simulated clock, meshes the
agents' Zenoh sessions on loopback and adds its own observer session, through which it records
the SITLs' ground truth and the agents' shared states. Readiness, failures and the end of the
run are all judged from what it observes, on simulated time.
"""

from __future__ import annotations

import logging
import math
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim_bridge.observer import SwarmObserver
from sim_bridge.radio import RadioParams
from sim_bridge.recording import RunRecord, RunRecorder
from swarm_agent.autopilots import arduplane
from swarm_agent.agent import check_peer_area_cells, check_turn_rate_reachable
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.core.frames import phi_to_heading_cw_from_north
from swarm_agent.messages import PeerStatus
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.zenoh_settings import ZenohSettings

log = logging.getLogger(__name__)


class NotReady(RuntimeError):
    """The swarm did not become ready in time; the message names what was missing."""


class ProcessFailed(RuntimeError):
    """A SITL or agent process exited during the run; the message ends with its log."""


@dataclass(frozen=True)
class SitlSettings:
    """The ``[sitl]`` section: how the simulated aircraft behave in swarm runs."""

    roll_tc_s: float = 0.5
    guided_timeout_s: float = 3.0
    loiter_radius_m: float = 60.0
    wind_speed_m_s: float = 0.0
    wind_from_deg: float = 0.0
    truth_rate_hz: float = 20.0

    @classmethod
    def from_dict(cls, raw: dict) -> "SitlSettings":
        return settings_from_dict(cls, raw, "sitl")

    def check(self, where: str = "sitl") -> list[Violation]:
        out = []
        for k, v in vars(self).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                out.append(Violation("number", f"{where}.{k}: must be a finite number, got {v!r}"))
            elif k in _SITL_POSITIVE and v <= 0:
                out.append(Violation("positive", f"{where}.{k}: must be > 0, got {v!r}"))
            elif k == "wind_speed_m_s" and v < 0:
                out.append(Violation("non_negative", f"{where}.{k}: must be >= 0, got {v!r}"))
        return out


_SITL_POSITIVE = ("roll_tc_s", "guided_timeout_s", "loiter_radius_m", "truth_rate_hz")


@dataclass(frozen=True)
class SwarmSections:
    """The tables of a scenario that a swarm run reads besides the swarm itself."""

    agent: AgentSettings
    radio: RadioParams
    sitl: SitlSettings


def swarm_sections(scenario: Scenario) -> SwarmSections:
    """``[agent]``, ``[radio]`` and ``[sitl]``, each validated, and what they must agree on with
    the swarm: every vehicle's turn-rate limit within the bank limit, area cells wider than the
    radio hears. Everything wrong is refused together, before any process starts; this is also
    what ``swarm-sim check`` checks."""
    problems: list[Violation] = []

    def table(cls, name: str):
        try:
            return cls.from_dict(dict(scenario.sections.get(name, {})))
        except ConfigError as exc:
            problems.extend(exc.violations)
            return None

    agent, radio, sitl = table(AgentSettings, "agent"), table(RadioParams, "radio"), table(SitlSettings, "sitl")
    if agent is not None:
        for v in scenario.vehicles:
            problems += _refusals(check_turn_rate_reachable, scenario, v.id, agent)
        if radio is not None:
            problems += _refusals(check_peer_area_cells, scenario, agent, radio.range_m)
    if problems:
        raise ConfigError(problems, "swarm run")
    return SwarmSections(agent, radio, sitl)


def _refusals(check, *args) -> list[Violation]:
    try:
        check(*args)
    except ConfigError as exc:
        return exc.violations
    return []


@dataclass(frozen=True)
class SwarmOptions:
    out_dir: Path
    speedup: float = 1.0
    duration_s: float | None = None  # default: the scenario's
    loss: float | None = None
    latency_ms: float | None = None
    jitter_ms: float | None = None
    seed: int | None = None
    ready_timeout_s: float = 60.0  # wall seconds for every aircraft to be ready
    lead_s: float = 4.0  # wall seconds between launch and simulated time 0
    progress: bool = True
    python: str = sys.executable
    aircraft_per_sitl: int = 1  # > 1: aircraft of one speed share a SITL process (each keeps its endpoint)


# Dozens of Zenoh sessions share two cores here: one receive worker and no separate acceptor
# or network runtimes per process (Zenoh's defaults are sized for one session per machine).
# A ZENOH_RUNTIME already in the environment wins.
ZENOH_RUNTIME = "(rx:(worker_threads:1),acc:(handover:app),net:(handover:app))"


def local_endpoint(socket_dir: Path, name: str) -> str:
    """A Zenoh listen endpoint on a Unix-domain socket: unlike a TCP port chosen in advance, it
    cannot be taken by another session's outgoing connection before its owner binds it."""
    return f"unixsock-stream/{socket_dir / (name + '.sock')}"


def sitl_groups(scenario: Scenario, per_process: int) -> list[list[int]]:
    """Vehicle ids in SITL processes: at most ``per_process`` each, one airspeed per process
    (the SITL's cruise settings are per process), in id order."""
    by_speed: dict[float, list[int]] = {}
    for v in sorted(scenario.vehicles, key=lambda v: v.id):
        by_speed.setdefault(v.params.speed_m_s, []).append(v.id)
    return [ids[k:k + per_process] for ids in by_speed.values() for k in range(0, len(ids), per_process)]


def sitl_name(vids: list[int]) -> str:
    """``sitl-3`` for one aircraft, ``sitl-3-7`` for ids 3..7, else the ids joined by ``_``."""
    if len(vids) == 1:
        return f"sitl-{vids[0]}"
    if vids == list(range(vids[0], vids[0] + len(vids))):
        return f"sitl-{vids[0]}-{vids[-1]}"
    return "sitl-" + "_".join(map(str, vids))


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path
    lines: "queue.Queue[str]" = field(default_factory=queue.Queue)

    def tail(self, n: int = 25) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return "(no log)"


class SwarmRun:
    """One run. Use as a context manager: leaving it stops every child process."""

    def __init__(self, config_path: Path, scenario: Scenario, options: SwarmOptions, overrides=()):
        self.config_path = Path(config_path)
        self.scenario = scenario
        self.options = options
        self.overrides = list(overrides)
        sections = swarm_sections(scenario)  # here, not in every agent's log
        self.agent_settings, self.sitl_settings = sections.agent, sections.sitl
        self.swarm_id = self.agent_settings.swarm_id
        self.duration_s = options.duration_s if options.duration_s is not None else scenario.duration_s
        self.children: list[Child] = []
        self.observer: SwarmObserver | None = None
        self.epoch_unix_s: float | None = None
        self.out = Path(options.out_dir)
        self.wall_time_s = 0.0
        self.failures: dict[str, str] = {}  # child name -> report
        self._socket_dir: Path | None = None

    # --- start -------------------------------------------------------------------------

    def __enter__(self) -> "SwarmRun":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        # sun_path holds 107 bytes: the sockets live in a short private directory, not under --out
        self._socket_dir = Path(tempfile.mkdtemp(prefix="swarm-zenoh-"))
        observer_endpoint = local_endpoint(self._socket_dir, "observer")
        agent_endpoints = {v.id: local_endpoint(self._socket_dir, f"agent-{v.id}") for v in self.scenario.vehicles}
        self.observer = SwarmObserver(ZenohSettings(mode="peer", listen=(observer_endpoint,)), self.swarm_id).open()
        self.epoch_unix_s = time.time() + self.options.lead_s
        endpoints: dict[int, str] = {}
        for group in sitl_groups(self.scenario, self.options.aircraft_per_sitl):
            endpoints.update(self._start_sitl(group, observer_endpoint))
        for vid, listen in agent_endpoints.items():
            others = [e for other, e in agent_endpoints.items() if other != vid]
            zenoh_file = self.out / "logs" / f"zenoh-{vid}.toml"
            zenoh_file.write_text(
                'mode = "peer"\n'
                f'listen = ["{listen}"]\n'
                f"connect = {[observer_endpoint, *others]!r}\n".replace("'", '"')
            )
            self._start_agent(vid, endpoints[vid], zenoh_file)

    def _spawn(self, name: str, cmd: list[str]) -> Child:
        log_path = self.out / "logs" / f"{name}.log"
        handle = open(log_path, "w")
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=handle, text=True, start_new_session=True,
            env={"ZENOH_RUNTIME": ZENOH_RUNTIME, **os.environ, "PYTHONUNBUFFERED": "1", "MAVLINK20": "1"},
        )
        child = Child(name, proc, log_path)
        threading.Thread(target=self._pump, args=(child, handle), daemon=True).start()
        self.children.append(child)
        return child

    @staticmethod
    def _pump(child: Child, handle) -> None:
        for line in child.proc.stdout:
            handle.write(line)
            handle.flush()
            child.lines.put(line.strip())

    def _start_sitl(self, vids: list[int], observer_endpoint: str) -> dict[int, str]:
        """One SITL process for ``vids`` (aircraft of one speed): their MAVLink URLs by id."""
        o, s = self.scenario.origin, self.sitl_settings
        specs = [self.scenario.vehicle(vid) for vid in vids]
        v = specs[0].params.speed_m_s
        origin = f"{o.lat_deg},{o.lon_deg},{o.alt_m}"
        cmd = [self.options.python, "-m", "sim_bridge.sitl.cli", "--count", str(len(vids))]
        for spec in specs:
            psi_deg = math.degrees(float(phi_to_heading_cw_from_north(spec.initial_heading_rad))) % 360.0
            cmd += ["--sysid", str(spec.id), "--endpoint", "tcpin:127.0.0.1:0",
                    f"--start={spec.initial_position_m[0]},{spec.initial_position_m[1]},{psi_deg}"]
        cmd += [
            f"--home={origin}", f"--swarm-origin={origin}",
            "--alt", str(self.agent_settings.altitude_m), "--airspeed", str(v),
            "--airspeed-min", str(0.5 * v), "--airspeed-max", str(1.5 * v),
            "--bank-limit-deg", str(self.agent_settings.bank_limit_deg), "--roll-tc", str(s.roll_tc_s),
            f"--wind={s.wind_speed_m_s},{s.wind_from_deg}", "--loiter-radius", str(s.loiter_radius_m),
            "--guided-timeout", str(s.guided_timeout_s), "--armed",
            "--speedup", str(self.options.speedup), "--start-epoch", repr(self.epoch_unix_s),
            "--truth-zenoh", "--zenoh-connect", observer_endpoint, "--swarm-id", self.swarm_id,
            "--truth-rate-hz", str(s.truth_rate_hz), "--tlog", str(self.out / "logs" / "sitl-{sysid}.tlog"),
        ]
        child = self._spawn(sitl_name(vids), cmd)
        urls: dict[int, str] = {}
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and len(urls) < len(vids):
            try:
                line = child.lines.get(timeout=0.2)
            except queue.Empty:
                if child.proc.poll() is not None:
                    break
                continue
            if line.startswith("SITL ready"):
                fields = dict(kv.split("=", 1) for kv in line.split()[2:])
                urls[int(fields["sysid"])] = "tcp:" + fields["endpoint"].split(":", 1)[1]
        if len(urls) < len(vids):
            raise ProcessFailed(f"{child.name} did not report ready:\n{child.tail()}")
        return urls

    def _start_agent(self, vid: int, mavlink_url: str, zenoh_file: Path) -> None:
        o = self.options
        cmd = [
            o.python, "-m", "sim_bridge.sim_agent", "--config", str(self.config_path), "--vehicle", str(vid),
            "--mavlink", mavlink_url, "--zenoh", str(zenoh_file), "--mission-start", repr(self.epoch_unix_s),
            "--stats", str(self.out / "logs" / f"agent-{vid}.json"),
        ]
        for item in self.overrides:
            cmd += ["--set", item]
        for flag, value in (("--loss", o.loss), ("--latency", o.latency_ms), ("--jitter", o.jitter_ms), ("--seed", o.seed)):
            if value is not None:
                cmd += [flag, str(value)]
        self._spawn(f"agent-{vid}", cmd)

    # --- run ---------------------------------------------------------------------------

    def check_children(self) -> None:
        """A dead SITL ends the run (its aircraft no longer exists); a dead agent is reported and
        the run goes on: its aircraft is still in the air, loitering, and the others must keep
        clear of it."""
        for child in self.children:
            code = child.proc.poll()
            if code is None or child.name in self.failures:
                continue
            report = f"{child.name} exited with status {code}; its log ends:\n{child.tail()}"
            self.failures[child.name] = report
            if child.name.startswith("sitl"):
                raise ProcessFailed(report)
            log.error("%s", report)
            print(f"error: {report}", file=sys.stderr)

    def sim_time_s(self) -> float:
        """The run's simulated time: the earliest of the SITLs' latest truth samples."""
        latest = [self.observer.latest_truth(v.id) for v in self.scenario.vehicles]
        if any(t is None for t in latest):
            return -math.inf
        return min(t.sim_time_s for t in latest)

    def missing(self) -> list[str]:
        """What keeps the swarm from being ready, one item per aircraft and reason."""
        out = []
        alive = self.observer.alive()
        for v in self.scenario.vehicles:
            truth, state = self.observer.latest_truth(v.id), self.observer.latest_state(v.id)
            if truth is None:
                out.append(f"vehicle {v.id}: no ground truth from its SITL")
            elif truth.mode != arduplane.GUIDED:
                out.append(f"vehicle {v.id}: SITL in mode {truth.mode}, not GUIDED")
            if v.id not in alive:
                out.append(f"vehicle {v.id}: agent not seen on Zenoh (no liveliness token)")
            elif state is None or state.status & PeerStatus.NOT_COMMANDING:
                out.append(f"vehicle {v.id}: agent not commanding yet")
        return out

    def wait_ready(self) -> None:
        deadline = time.monotonic() + self.options.ready_timeout_s
        while True:
            self.check_children()
            if self.failures:
                raise ProcessFailed("before the swarm was ready: " + "\n".join(self.failures.values()))
            missing = self.missing()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise NotReady("swarm not ready after %g s:\n  %s" % (self.options.ready_timeout_s, "\n  ".join(missing)))
            time.sleep(0.1)

    def fly(self, until_s: float | None = None) -> None:
        """Run until simulated time ``until_s`` (default: the run's duration)."""
        end = self.duration_s if until_s is None else min(until_s, self.duration_s)
        bar = None
        if self.options.progress:
            from tqdm import tqdm

            bar = tqdm(total=round(self.duration_s), desc=f"{self.scenario.name} swarm", unit="sim s")
        try:
            while True:
                self.check_children()
                t = self.sim_time_s()
                if bar is not None and t > 0:
                    bar.update(max(0, min(round(t), bar.total) - bar.n))
                if t >= end:
                    break
                time.sleep(0.1)
        finally:
            # the simulated span starts at the epoch (simulated time 0), not when this call did:
            # the swarm was already flying while the launcher waited for readiness
            self.wall_time_s = max(0.0, time.time() - self.epoch_unix_s)
            if bar is not None:
                bar.close()

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def stop(self) -> None:
        """SIGTERM the agents, then the SITLs (so that no SITL loiters for a live agent); kill stragglers."""
        agents = [c for c in self.children if c.name.startswith("agent")]
        sitls = [c for c in self.children if c.name.startswith("sitl")]
        for group in (agents, sitls):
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
        if self.observer is not None:
            self.observer.close()
            self.observer = None
        if self._socket_dir is not None:
            shutil.rmtree(self._socket_dir, ignore_errors=True)
            self._socket_dir = None

    # --- record ------------------------------------------------------------------------

    def record(self, sample_rate_hz: float | None = None) -> RunRecord:
        """Ground truth (and the agents' auxiliaries) resampled on one simulated-time grid."""
        rate = sample_rate_hz or self.sitl_settings.truth_rate_hz
        truth, states = self.observer.truth(), self.observer.states()
        gains = self.scenario.gains()
        reached = max((samples[-1].sim_time_s for samples in truth.values() if samples), default=0.0)
        end = min(self.duration_s, reached)  # an interrupted run ends where it was stopped
        grid = np.arange(0.0, end + 1e-9, 1.0 / rate)
        recorder = RunRecorder(
            scenario=self.scenario.name, mode="swarm", step_s=1.0 / self.agent_settings.control_rate_hz,
            params=self.scenario.metrics_params(), ids=self.scenario.ids, r_b_m=gains.r_b_m,
            turn_rate_limit_rad_s=gains.turn_rate_limit_rad_s, n_samples=len(grid),
        )
        n = len(self.scenario.vehicles)
        pos = np.full((len(grid), n, 2), np.nan)
        heading = np.full((len(grid), n), np.nan)
        omega = np.full((len(grid), n), np.nan)
        aux = np.full((len(grid), n, 2), np.nan)
        for k, v in enumerate(self.scenario.vehicles):
            samples = truth.get(v.id, [])
            if samples:
                t = np.array([s.sim_time_s for s in samples])
                inside = (grid >= t[0]) & (grid <= t[-1])
                pos[inside, k, 0] = np.interp(grid[inside], t, [s.east_m for s in samples])
                pos[inside, k, 1] = np.interp(grid[inside], t, [s.north_m for s in samples])
                phi = np.unwrap([s.phi_ccw_from_east_rad for s in samples])
                heading[inside, k] = np.angle(np.exp(1j * np.interp(grid[inside], t, phi)))
                omega[inside, k] = -np.interp(grid[inside], t, [s.yaw_rate_rad_s for s in samples])
            shared = [s for s in states.get(v.id, []) if not s.status & PeerStatus.NOT_COMMANDING]
            if shared:
                t = np.array([s.time_s - self.epoch_unix_s for s in shared])
                order = np.argsort(t)
                t = t[order]
                inside = (grid >= t[0]) & (grid <= t[-1])
                for c in range(2):
                    values = np.array([s.aux_position_m[c] for s in shared])[order]
                    aux[inside, k, c] = np.interp(grid[inside], t, values)
        tracks = self.scenario.tracks()
        for j, t in enumerate(grid):
            desired, _ = tracks.evaluate(t)
            recorder.append(t, pos[j], heading[j], aux[j], desired, omega[j])
        return recorder.finish(
            wall_time_s=self.wall_time_s,
            extra={"speedup": self.options.speedup, "processes": len(self.children),
                   "observer_dropped": dict(self.observer.dropped)},
        )
