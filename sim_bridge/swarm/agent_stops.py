"""A swarm run in which one agent stops mid-encounter: killed (SIGKILL) or frozen (SIGSTOP for a
while of flight, then let go), on either autopilot; what its aircraft and the others did.

:func:`fly_with_an_agent_stopped` flies the run; the stop comes ``heard_s`` after the two
aircraft came well within radio range (the firmware's clocks run behind the launcher's on a
loaded machine, so no fixed time says when), before their auxiliaries meet. The
:class:`AgentStop` it returns holds what the stopped aircraft's peers last heard of it (its loiter
point and ghost radius), the ground truth, and the measures the safety argument is about
(docs/zenoh.md, "Why ghosts keep separation"). :func:`plot_agent_stop` draws one.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

from sim_bridge.output.metrics import compute_metrics
from sim_bridge.sitl.truth import TruthState
from sim_bridge.swarm.launcher import SwarmRun
from sim_bridge.swarm.options import SwarmOptions
from swarm_agent.config.scenario import load_scenario
from swarm_agent.messages import PeerState

STOPS = {"kill": "killed", "freeze": "frozen"}
IN_RANGE_FRACTION = 0.8  # of the radio range R: "well within"


@dataclass
class AgentStop:
    """One run: ``stopped`` is vehicle ``stopped_id``'s agent, stopped at ``stopped_s``."""

    autopilot: str
    stop: str
    stopped_id: int
    stopped_s: float
    freeze_s: float
    last_heard: PeerState  # what the peers last heard of it before it stopped
    truth: dict[int, list[TruthState]]
    metrics: dict
    failures: dict[str, str]
    agent_stats: dict[int, dict]  # agents' statistics files, by vehicle id (a killed one has none)
    safe_distance_m: float

    def after(self, vid: int, until_s: float = math.inf) -> list[TruthState]:
        return [t for t in self.truth[vid] if self.stopped_s < t.sim_time_s < until_s]

    def stray_m(self, until_s: float = math.inf) -> float:
        """How far the stopped aircraft got from the loiter point its peers last heard."""
        point = self.last_heard.ghost_point_m
        return max(math.dist(point, (t.east_m, t.north_m)) for t in self.after(self.stopped_id, until_s))

    def clearance_m(self, other_id: int) -> float:
        """How close ``other_id`` came to the stopped aircraft's ghost disc (loiter point, ghost radius)."""
        point = self.last_heard.ghost_point_m
        nearest = min(math.dist(point, (t.east_m, t.north_m)) for t in self.after(other_id))
        return nearest - self.last_heard.ghost_radius_m

    def row(self) -> dict:
        until = self.stopped_s + self.freeze_s if self.stop == "freeze" else math.inf
        return {"autopilot": self.autopilot, "stop": self.stop, "stopped_s": round(self.stopped_s, 1),
                "ghost_radius_m": round(self.last_heard.ghost_radius_m, 1), "stray_m": round(self.stray_m(until), 1),
                "min_vehicle_distance_m": round(self.metrics["min_vehicle_distance_m"], 1),
                "separation_violations": self.metrics["separation_violations"]}


def _fly_into_radio_range(run: SwarmRun, a: int, b: int, range_m: float, heard_s: float) -> None:
    while True:
        ta, tb = run.observer.latest_truth(a), run.observer.latest_truth(b)
        if ta is not None and tb is not None and \
                math.dist((ta.east_m, ta.north_m), (tb.east_m, tb.north_m)) < IN_RANGE_FRACTION * range_m:
            break
        run.fly(until_s=run.sim_time_s() + 2.0)
    run.fly(until_s=run.sim_time_s() + heard_s)


def _stop(run: SwarmRun, vid: int, stop: str, freeze_s: float, speedup: float) -> None:
    child = run.child(f"agent-{vid}")
    if stop == "kill":
        os.killpg(child.proc.pid, signal.SIGKILL)
        return
    os.kill(child.proc.pid, signal.SIGSTOP)
    try:
        time.sleep(freeze_s / speedup)
    finally:
        os.kill(child.proc.pid, signal.SIGCONT)


def fly_with_an_agent_stopped(config: Path, out_dir: Path, *, autopilot: str, stop: str, speedup: float,
                              duration_s: float, arduplane: Path | None = None, stopped_id: int = 2,
                              other_id: int = 1, heard_s: float = 10.0, freeze_s: float = 20.0,
                              lead_s: float = SwarmOptions.lead_s) -> AgentStop:
    """Fly ``config`` and stop vehicle ``stopped_id``'s agent once ``other_id`` is well within radio
    range of it; ``freeze_s`` is of flight (simulated time); ``lead_s`` as ``SwarmOptions``'."""
    if stop not in STOPS:
        raise ValueError(f"stop: one of {tuple(STOPS)}, got {stop!r}")
    scenario = load_scenario(config)
    options = SwarmOptions(out_dir=out_dir, speedup=speedup, duration_s=duration_s, progress=False, lead_s=lead_s,
                           autopilot=autopilot, arduplane=arduplane)
    with SwarmRun(config, scenario, options) as run:
        run.start()
        run.wait_ready()
        _fly_into_radio_range(run, stopped_id, other_id, scenario.geometry.comm_range_m, heard_s)
        last = run.observer.latest_state(stopped_id)
        stopped_s = run.sim_time_s()
        _stop(run, stopped_id, stop, freeze_s, speedup)
        run.fly()
        truth = run.observer.truth()
        metrics = compute_metrics(run.record())
        failures = dict(run.failures)
    stats = {v.id: json.loads(p.read_text()) for v in scenario.vehicles
             if (p := Path(out_dir) / "logs" / f"agent-{v.id}.json").exists()}
    return AgentStop(autopilot, stop, stopped_id, stopped_s, freeze_s, last, truth, metrics, failures, stats,
                     scenario.geometry.safe_distance_m)


def plot_agent_stop(ax, run: AgentStop, other_id: int = 1) -> None:
    """Around the stopped aircraft's loiter point (two ghost radii each way): its path before and
    after the stop, its ghost disc, and the other's path where it comes into view; the title
    says how near the other came."""
    from matplotlib.patches import Circle

    point, radius = run.last_heard.ghost_point_m, run.last_heard.ghost_radius_m
    for vid, colour, label in ((run.stopped_id, "tab:red", "stopped"), (other_id, "tab:blue", "the other")):
        before = [t for t in run.truth[vid] if t.sim_time_s <= run.stopped_s]
        after = run.after(vid)
        ax.plot([t.east_m for t in before], [t.north_m for t in before], color=colour, lw=0.8, alpha=0.35,
                label=f"vehicle {vid} before the stop")
        ax.plot([t.east_m for t in after], [t.north_m for t in after], color=colour, lw=1.2,
                label=f"vehicle {vid} ({label}) after it")
    ax.add_patch(Circle(point, radius, fill=True, alpha=0.12, color="tab:red", label=f"ghost disc, d = {radius:.0f} m"))
    ax.add_patch(Circle(point, radius, fill=False, lw=0.8, ls="--", color="tab:red"))
    ax.plot(*point, "x", color="tab:red", ms=8, label="loiter point shared")
    ax.set_xlim(point[0] - 2 * radius, point[0] + 2 * radius)
    ax.set_ylim(point[1] - 2 * radius, point[1] + 2 * radius)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    frozen = f" for {run.freeze_s:g} s" if run.stop == "freeze" else ""
    ax.set_title(f"{run.autopilot}: agent {run.stopped_id} {STOPS[run.stop]}{frozen} at t = {run.stopped_s:.0f} s\n"
                 f"vehicle {other_id} never nearer than {run.clearance_m(other_id) + radius:.0f} m to the point; "
                 f"min separation {run.metrics['min_vehicle_distance_m']:.0f} m", fontsize=9)
