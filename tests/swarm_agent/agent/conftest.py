"""Fixtures for the agent tests: a real SITL subprocess, the agent in-process, Zenoh on loopback.

``flight(...)`` starts, for one aircraft of a temporary scenario (which ``extends``
config/sitl_headon.toml):

* a SITL subprocess placed like the scenario's vehicle, with ``--start-epoch`` equal to the
  agent's mission start (trajectory time = simulated time) and ground truth on Zenoh;
* a ``SwarmObserver`` (the launcher's) listening on a free port, to which the SITL and the
  agent connect: it records the truth and every state the agent shares;
* the ``Agent``, driven by ``swarm_agent.daemon.run`` (the daemon's own loop, reconnection
  included) in a thread. Each ``run_once`` holds ``Flight.lock`` so that a test can look at
  the agent's state between ticks (``Flight.inspect``).

Waits are on simulated time (the SITL's truth) or on agent state, each with a generous
wall-clock cap, so a loaded machine makes the tests slower, not flaky.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from sim_bridge.swarm.observer import SwarmObserver  # noqa: E402
from sim_bridge.swarm.options import SitlSettings  # noqa: E402
from sim_bridge.swarm.sitl_command import sitl_command  # noqa: E402
from swarm_agent.config.zenoh_settings import ZenohSettings  # noqa: E402
from tests.sim_bridge.sitl.sitl_harness import Client, SitlProcess  # noqa: E402

REPO = Path(__file__).resolve().parents[3]
BASE_SCENARIO = REPO / "config" / "sitl_headon.toml"
ORIGIN = "-35.363261,149.165230,584"  # the scenario default origin (DEFAULT_ORIGIN)
SWARM_ID = "headon"  # [agent] swarm_id of sitl_headon.toml
R_B_M = 345.6
WALL_CAP_S = 90.0
GUIDED_TIMEOUT_S = 10.0  # the SITLs' GUIDED setpoint timeout in these tests (see sitl_args)
PYTHON = sys.executable

# Vehicle 1 of sitl_headon.toml: eastbound from (-1500, 0).
VEHICLE_1 = {"id": 1, "initial_heading_rad": 0.0,
             "trajectory": {"kind": "line", "start_m": [-1500.0, 0.0], "velocity_m_s": [6.0, 0.0]}}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def write_scenario(path: Path, vehicles: list[dict], name: str = "agent_test", **sections: dict) -> Path:
    """A scenario that extends sitl_headon.toml; ``vehicles`` replaces the base's list."""
    lines = ["[scenario]", f'extends = "{BASE_SCENARIO}"', f'name = "{name}"']
    lines += [f"{k} = {_toml_value(v)}" for k, v in sections.pop("scenario", {}).items()]
    for section, table in sections.items():
        lines += ["", f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    for v in vehicles:
        lines += ["", "[[vehicles]]", 'type = "uav"'] + [f"{k} = {_toml_value(x)}" for k, x in v.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def sitl_args(scenario, vehicle_id: int, settings, speedup: float, epoch: float, observer_endpoint: str | None,
              extra=()) -> list[str]:
    """The launcher's SITL command for one vehicle of a scenario (sim_bridge.swarm.sitl_command), with
    ``extra`` arguments after it; its endpoint is left to SitlProcess (or to ``extra``)."""
    # 10 s, not ArduPlane's 3 s: at speed-up 10 on a loaded machine a SITL that falls behind its
    # clock catches up in a burst faster than any agent can answer (0.3 s wall is too tight);
    # still within the ghost margin: 12 m/s * 10 s + 80 m loiter <= r_B = 345.6 m
    sitl = SitlSettings(guided_timeout_s=GUIDED_TIMEOUT_S)
    return sitl_command(scenario, [vehicle_id], settings, sitl, speedup=speedup, epoch_unix_s=epoch,
                        observer_endpoint=observer_endpoint, endpoint=None, python=PYTHON) + list(extra)


def wait_until(pred, what: str, wall_timeout_s: float = WALL_CAP_S, period_s: float = 0.05, detail=lambda: ""):
    """Poll ``pred`` until it returns something truthy; AssertionError (with ``detail()``) on timeout."""
    deadline = time.monotonic() + wall_timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {wall_timeout_s:g} s wall waiting for {what}\n{detail()}")
        time.sleep(period_s)


@dataclass
class Flight:
    """One aircraft: SITL subprocess, observer, in-process agent on the daemon's loop."""

    tmp: Path
    scenario_path: Path
    vehicle_id: int
    speedup: float
    epoch: float
    sitl: SitlProcess
    observer: SwarmObserver
    observer_endpoint: str
    agent_endpoint: str
    sitl_argv: list = field(default_factory=list)
    agent: object = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    stop_event: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    errors: list = field(default_factory=list)
    clients: list = field(default_factory=list)

    # --- simulated time and truth ---------------------------------------------------------

    def truth(self):
        """The SITL's latest true state, waiting for the first: the agent can engage before the
        observer has heard a truth sample."""
        return wait_until(lambda: self.observer.latest_truth(self.vehicle_id), "a truth sample from the SITL")

    def sim_s(self) -> float:
        t = self.observer.latest_truth(self.vehicle_id)
        return -math.inf if t is None else t.sim_time_s

    def wait_sim(self, sim_s: float, wall_timeout_s: float = WALL_CAP_S) -> None:
        wait_until(lambda: self.sim_s() >= sim_s, f"simulated time {sim_s:g} s", wall_timeout_s,
                   detail=self.describe)

    def sleep_sim(self, seconds: float) -> None:
        self.wait_sim(self.sim_s() + seconds)

    def truth_position_at(self, t_sim: float) -> tuple[float, float]:
        """The SITL's true East/North at simulated time t_sim (linear between 20 Hz samples)."""
        import numpy as np

        self.wait_sim(t_sim)  # the truth stream can lag the agent's own publication
        tr = self.observer.truth()[self.vehicle_id]
        t = [s.sim_time_s for s in tr]
        assert t[0] <= t_sim <= t[-1], (t_sim, t[0], t[-1])
        return (float(np.interp(t_sim, t, [s.east_m for s in tr])), float(np.interp(t_sim, t, [s.north_m for s in tr])))

    def states(self):
        """Every state the agent shared, as the observer received them."""
        return self.observer.states().get(self.vehicle_id, [])

    # --- the agent ------------------------------------------------------------------------

    def inspect(self, fn):
        """Call fn(agent) between two ticks of the agent's loop."""
        with self.lock:
            return fn(self.agent)

    def wait_agent(self, pred, what: str, wall_timeout_s: float = WALL_CAP_S):
        return wait_until(lambda: self.inspect(pred), what, wall_timeout_s, detail=self.describe)

    def wait_phase(self, name: str, wall_timeout_s: float = WALL_CAP_S):
        return self.wait_agent(lambda a: a.phase.name == name, f"agent phase {name}", wall_timeout_s)

    def setpoints(self) -> int:
        return self.inspect(lambda a: a.autopilot.counters["setpoints"])

    def describe(self) -> str:
        parts = [f"sim time {self.sim_s():.1f} s"]
        if self.agent is not None:
            parts.append(f"agent: {self.inspect(lambda a: a.stats())}")
        if self.errors:
            parts.append(f"agent loop raised: {self.errors!r}")
        try:
            parts.append("SITL log tail:\n" + "\n".join(self.sitl.log_path.read_text().splitlines()[-15:]))
        except OSError:
            pass
        return "\n".join(parts)

    def gcs(self) -> Client:
        """A separate ground station on the SITL's MAVLink endpoint."""
        client = self.sitl.connect()
        self.clients.append(client)
        return client

    def _loop(self) -> None:
        from swarm_agent import daemon

        agent = self.agent
        unlocked = agent.run_once

        def run_once(timeout_s: float = 0.02) -> None:
            with self.lock:
                unlocked(min(timeout_s, 0.01))
            time.sleep(0.0005)  # let inspectors in between ticks

        agent.run_once = run_once
        try:
            daemon.run(agent, self.stop_event)
        except BaseException as exc:  # reported by describe() and by the fixture
            self.errors.append(exc)
            raise

    def start_loop(self) -> None:
        self.thread = threading.Thread(target=self._loop, name=f"agent-{self.vehicle_id}", daemon=True)
        self.thread.start()

    def stop_loop(self) -> None:
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(timeout=20)


def make_agent(scenario, vehicle_id: int, settings, mavlink_url: str, zenoh_settings: ZenohSettings,
               peer_filter=None):
    """Agent, ArduPlane and PeerLink wired as swarm_agent.daemon.serve does (not started)."""
    from swarm_agent.agent import Agent
    from swarm_agent.autopilots.arduplane import ArduPlane
    from swarm_agent.config.signing_key import read_key_file
    from swarm_agent.core.frames import GeoOrigin
    from swarm_agent.transport.mavlink_link import AutopilotSettings
    from swarm_agent.transport.peers import PeerLink

    o = scenario.origin
    key = read_key_file(settings.signing_key_file) if settings.signing_key_file else None
    autopilot = ArduPlane(
        AutopilotSettings(url=mavlink_url, system_id=vehicle_id, telemetry_rate_hz=settings.control_rate_hz,
                          heartbeat_timeout_s=settings.heartbeat_timeout_s, signing_key=key),
        GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m),
    )
    peers = PeerLink(zenoh_settings, settings.swarm_id, vehicle_id)
    peers.open()
    try:
        autopilot.open()
        return Agent(scenario, vehicle_id, settings, autopilot, peers, peer_filter)
    except BaseException:
        autopilot.close()
        peers.close()
        raise


@pytest.fixture
def flight(tmp_path):
    """flight(vehicles=[...], agent={...}, speedup=10, sitl_extra=(), peer_filter_factory=None) -> Flight.

    The agent is started (streams requested, GUIDED selected, speed and altitude held) and its
    loop is running when this returns.
    """
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import load_scenario

    made: list[Flight] = []
    extra_cleanup: list = []

    def start(vehicles=(VEHICLE_1,), agent=None, speedup: float = 10.0, sitl_extra=(), overrides=(),
              peer_filter_factory=None, lead_s: float = 1.5, sections=None) -> Flight:
        n = len(made)
        path = write_scenario(tmp_path / f"scenario{n}.toml", list(vehicles), agent=dict(agent or {}),
                              **(sections or {}))
        scenario = load_scenario(path, list(overrides))
        vid = scenario.vehicles[0].id
        raw = dict(scenario.sections.get("agent", {}))
        epoch = time.time() + lead_s
        raw["mission_start_s"] = epoch
        settings = AgentSettings.from_dict(raw)
        obs_port, agent_port = free_port(), free_port()
        observer_endpoint = f"tcp/127.0.0.1:{obs_port}"
        observer = SwarmObserver(ZenohSettings(mode="peer", listen=(observer_endpoint,)), settings.swarm_id).open()
        extra_cleanup.append(observer.close)
        argv = sitl_args(scenario, vid, settings, speedup, epoch, observer_endpoint, sitl_extra)
        sitl = SitlProcess(argv, tmp_path / f"sitl{n}.log")
        extra_cleanup.append(sitl.stop)
        f = Flight(tmp_path, path, vid, speedup, epoch, sitl, observer, observer_endpoint,
                   f"tcp/127.0.0.1:{agent_port}", argv)
        made.append(f)
        zs = ZenohSettings(mode="peer", listen=(f.agent_endpoint,), connect=(observer_endpoint,))
        pf = peer_filter_factory(scenario, vid) if peer_filter_factory else None
        f.agent = make_agent(scenario, vid, settings, f"tcp:127.0.0.1:{sitl.port()}", zs, pf)
        f.agent.start()
        f.start_loop()
        return f

    start.tmp = tmp_path
    start.cleanup = extra_cleanup
    yield start
    for f in made:
        f.stop_loop()
        for c in f.clients:
            c.close()
        if f.agent is not None:
            f.agent.peers.close()
            f.agent.autopilot.close()
        f.sitl.stop()  # also a SITL a test started in place of the first one
    for fn in reversed(extra_cleanup):
        try:
            fn()
        except Exception:
            pass
    for f in made:
        assert not f.errors, f"agent loop raised: {f.errors!r}"
