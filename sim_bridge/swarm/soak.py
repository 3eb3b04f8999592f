"""``swarm-sim soak``: a long swarm run under faults drawn from a seed, one on top of another, and
what it left: separation, recoveries, deadlines, and every process's memory and descriptors
(docs/faults.md, "Soak").

The schedule (``draw_faults``) is a Poisson process of ``faults_per_min`` a simulated minute
on average, from ``warm_up_s`` until ``quiet_end_s`` before the end. Each arrival draws a kind
(``SOAK_FAULTS``), an aircraft and a duration; faults on one target (an agent process, a SITL, an
aircraft's link, the router, the core) never overlap, faults on different targets do. A killed
agent is started again after its fault's duration and rejoins. SITLs are frozen, never killed: a
killed autopilot is a lost aircraft, and one started again would appear where it began.

``ProcessSampler`` reads every child's resident memory and open descriptors from ``/proc``
every ``sample_period_s`` of simulated time. A process is judged once it lived ``judged_after_s``
(or half the soak, if shorter) past its first sample taken ``warm_up_s`` after it started. It
grew when the least of its last ``TAIL_SAMPLES`` samples is above that first one by more than
``GROWTH_MIB`` and ``GROWTH_FRACTION`` together, or by more than ``FD_GROWTH`` descriptors: a
leak raises every late sample, where the burst that follows a freeze (a backlog read at once)
leaves a peak the allocators give back within minutes. The launcher is judged less the record
it keeps by design (every truth sample and state, ``SwarmObserver.kept_bytes``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sim_bridge.output.run_files import write_run_output
from sim_bridge.swarm.faults import Fault, check_faults
from sim_bridge.swarm.launcher import SwarmRun
from swarm_agent.config.errors import ConfigError, Violation

# kind: (fault kind, target, (shortest, longest) duration in simulated seconds; None: none)
SOAK_FAULTS = {
    "kill:agent": ("kill", "agent", (5.0, 20.0)),  # restarted after the duration
    "freeze:agent": ("freeze", "agent", (1.0, 8.0)),
    "freeze:sitl": ("freeze", "sitl", (0.5, 3.0)),
    "cut:agent": ("cut", "agent", (2.0, 15.0)),
    "skew:sitl": ("skew", "sitl", (5.0, 15.0)),
    "starve:core": ("starve", "core", (5.0, 20.0)),
    "restart:router": ("restart", "router", None),  # only with a router
}
SKEW_RANGE_S = (1.0, 5.0)  # how far a skewed clock is off, either way
GROWTH_MIB = 16.0
GROWTH_FRACTION = 0.10
FD_GROWTH = 4
TAIL_SAMPLES = 3  # a process is judged by the least of its last three samples (three minutes)
HOST_BEHIND_FRACTION = 0.01  # more of the agents' ticks missed than this: the host did not keep the speedup


@dataclass(frozen=True)
class SoakSettings:
    """What ``swarm-sim soak`` asks besides the run's own options."""

    hours: float
    faults_per_min: float = 2.0  # on average; 2: one every 30 simulated seconds
    seed: int = 0
    warm_up_s: float = 60.0  # simulated seconds before the first fault, and before a process's first sample
    quiet_end_s: float = 60.0  # no fault ends later than this before the end: each has time to recover
    sample_period_s: float = 60.0  # simulated seconds between looks at the processes
    judged_after_s: float = 600.0  # a process lived this long past its first sample (or half the soak) to be judged

    def __post_init__(self) -> None:
        problems = []
        if not (math.isfinite(self.hours) and self.hours > 0):
            problems.append(Violation("hours", f"--hours: a positive number of simulated hours, got {self.hours!r}"))
        if not (math.isfinite(self.faults_per_min) and self.faults_per_min >= 0):
            problems.append(Violation("faults", f"--faults: faults a simulated minute, >= 0, got {self.faults_per_min!r}"))
        elif self.hours > 0 and self.duration_s <= self.warm_up_s + self.quiet_end_s:
            problems.append(Violation("hours", f"--hours: longer than the warm-up and quiet end "
                                               f"({self.warm_up_s + self.quiet_end_s:g} s) together"))
        if problems:
            raise ConfigError(problems, "soak")

    @property
    def duration_s(self) -> float:
        return self.hours * 3600.0

    @property
    def judged_span_s(self) -> float:
        """How long a process must have been watched for its growth to count."""
        return min(self.judged_after_s, (self.duration_s - self.warm_up_s) / 2.0)


def draw_faults(vehicle_ids, settings: SoakSettings, router: bool, agents_alone: bool = True) -> list[Fault]:
    """The soak's fault schedule, the same for the same seed, vehicles and settings. Router
    restarts only with a ``router``; agent kills and freezes only when each agent has a process
    of its own (``agents_alone``)."""
    rng = np.random.default_rng(settings.seed)
    kinds = [k for k in SOAK_FAULTS if (router or k != "restart:router")
             and (agents_alone or k not in ("kill:agent", "freeze:agent"))]
    ids = sorted(vehicle_ids)
    busy_until: dict[tuple, float] = {}
    faults = []
    t = settings.warm_up_s
    last_end = settings.duration_s - settings.quiet_end_s
    mean_gap_s = 60.0 / settings.faults_per_min if settings.faults_per_min > 0 else math.inf
    while True:
        t += rng.exponential(mean_gap_s)
        if t >= last_end:
            return faults
        name = kinds[rng.integers(len(kinds))]
        kind, target, span = SOAK_FAULTS[name]
        duration = None if span is None else float(rng.uniform(*span))
        value = float(rng.choice((-1.0, 1.0)) * rng.uniform(*SKEW_RANGE_S)) if kind == "skew" else None
        vid = ids[rng.integers(len(ids))] if target in ("agent", "sitl") else None
        end = t + (duration or 0.0)
        key = (target if kind != "cut" else "link", vid)
        if end >= last_end or busy_until.get(key, -math.inf) > t:
            continue  # that target is already under a fault: this arrival is dropped, not moved
        busy_until[key] = end + 1.0  # and a second between two faults of one target
        faults.append(Fault(kind, target, vid, round(t, 2), None if duration is None else round(duration, 2),
                            None if value is None else round(value, 2)))


def kind_of(fault: Fault) -> str:
    """``kill:agent``, ``restart:router``...: a fault's kind and target, without the aircraft."""
    return f"{fault.kind}:{fault.target}"


@dataclass
class ProcessRecord:
    """One process's samples: (simulated s, resident KiB, open descriptors)."""

    name: str
    pid: int
    started_s: float
    samples: list[tuple[float, int, int]] = field(default_factory=list)


def read_process(pid: int) -> tuple[int, int] | None:
    """(resident KiB, open descriptors) of a live process; None if it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            rss = next((int(line.split()[1]) for line in f if line.startswith("VmRSS:")), 0)
        return rss, len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, ValueError):
        return None


class ProcessSampler:
    """Every child of a run (and the launcher, as ``launcher``, less ``record_bytes`` it keeps),
    looked at every ``settings.sample_period_s`` of simulated time: ``tick(sim_s, children,
    record_bytes)`` from the run's loop."""

    def __init__(self, settings: SoakSettings):
        self.settings = settings
        self.records: dict[str, ProcessRecord] = {}  # by name: unique per process started, where a pid may recur
        self._next_s = 0.0

    def tick(self, sim_s: float, children, record_bytes: int = 0) -> None:
        if sim_s < self._next_s:
            return
        self._next_s = sim_s + self.settings.sample_period_s
        self.sample(sim_s, children, record_bytes)

    def sample(self, sim_s: float, children, record_bytes: int = 0) -> None:
        for name, pid in [("launcher", os.getpid()), *((c.name, c.proc.pid) for c in children
                                                       if c.proc.poll() is None)]:
            seen = read_process(pid)
            if seen is None:
                continue
            if name == "launcher":
                seen = (seen[0] - record_bytes // 1024, seen[1])
            record = self.records.setdefault(name, ProcessRecord(name, pid, sim_s if sim_s > 1.0 else 0.0))
            record.samples.append((sim_s, *seen))

    def report(self) -> list[dict]:
        """Each process's first sample after its warm-up, the least of its last ``TAIL_SAMPLES``
        (``rss_mib``, ``fds``: first and end), its peak, and whether it grew."""
        out = []
        for r in self.records.values():
            settled = [s for s in r.samples if s[0] >= r.started_s + self.settings.warm_up_s] or r.samples[-1:]
            first, last = settled[0], r.samples[-1]
            tail = settled[1:][-TAIL_SAMPLES:] or [first]
            end_kib, end_fds = min(s[1] for s in tail), min(s[2] for s in tail)
            judged = last[0] - first[0] >= self.settings.judged_span_s
            grew = judged and (end_kib - first[1] > max(GROWTH_MIB * 1024, GROWTH_FRACTION * first[1])
                               or end_fds - first[2] > FD_GROWTH)
            out.append({"name": r.name, "pid": r.pid, "from_s": first[0], "to_s": last[0],
                        "rss_mib": [round(first[1] / 1024, 1), round(end_kib / 1024, 1)], "fds": [first[2], end_fds],
                        "peak_rss_mib": round(max(s[1] for s in settled) / 1024, 1), "judged": judged, "grew": grew})
        return sorted(out, key=lambda p: (p["name"] != "launcher", p["name"]))


def percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def soak_report(settings: SoakSettings, faults: list[Fault], fault_report: list[dict], metrics: dict,
                processes: list[dict], agent_stats: list[dict], n_aircraft: int) -> dict:
    """``soak.json``: what the soak flew and what it left."""
    by_kind: dict[str, int] = {}
    applied = {f["spec"]: f for f in fault_report}
    for f in faults:
        if applied.get(f.spec, {}).get("applied_s") is not None:
            by_kind[kind_of(f)] = by_kind.get(kind_of(f), 0) + 1
    recoveries = [f["recovery_s"] for f in fault_report if f["recovery_s"] is not None]
    unrecovered = [f["spec"] for f in fault_report if f["applied_s"] is not None and f["recovery_s"] is None]
    flown_s = metrics.get("duration_s") or 0.0
    return {
        "hours": settings.hours, "seed": settings.seed, "faults_per_min": settings.faults_per_min,
        "simulated_s": flown_s, "aircraft_hours": round(n_aircraft * flown_s / 3600.0, 3),
        "faults": {"scheduled": len(faults), "applied": sum(by_kind.values()), "by_kind": dict(sorted(by_kind.items()))},
        "recovery_s": {"p50": percentile(recoveries, 50), "p95": percentile(recoveries, 95),
                       "max": max(recoveries, default=None), "unrecovered": unrecovered},
        "separation": {"min_vehicle_distance_m": metrics.get("min_vehicle_distance_m"),
                       "separation_violations": metrics.get("separation_violations"),
                       "min_aux_distance_m": metrics.get("min_aux_distance_m"),
                       "aux_violations": metrics.get("aux_violations")},
        "deadlines": deadlines(agent_stats),
        "processes": processes,
        "grew": [p["name"] for p in processes if p["grew"]],
    }


def deadlines(agent_stats: list[dict]) -> dict:
    """The agents' ticks, those that missed their deadline, and whether the host fell behind: more
    than ``HOST_BEHIND_FRACTION`` missed. Then a lost separation may be the host's, not the law's."""
    ticks = sum(a.get("timing", {}).get("ticks", 0) for a in agent_stats)
    missed = sum(a.get("timing", {}).get("deadline_misses", 0) for a in agent_stats)
    return {"ticks": ticks, "missed": missed, "host_behind": missed > HOST_BEHIND_FRACTION * ticks}


def fly_soak(config_path, scenario, options, settings: SoakSettings, overrides=(), plots: bool = True,
             warn=None) -> tuple[dict, dict]:
    """The soak flown: (``soak.json``'s report, ``metrics.json``), both written to the run's
    directory with the run's own output (``faults.json``, and the figures with ``plots``).
    ``options``: a ``SwarmOptions`` whose duration and faults the soak sets; ``warn``, if given,
    is handed the run's warnings (``SwarmRun.warnings``) before anything starts. ProcessFailed and
    NotReady as ``SwarmRun`` raises them."""
    router = options.zenoh_router is not None
    faults = draw_faults([v.id for v in scenario.vehicles], settings, router, options.agents_per_process == 1)
    check_faults(faults, router=router, duration_s=settings.duration_s, agents_per_process=options.agents_per_process)
    options = replace(options, duration_s=settings.duration_s, faults=tuple(faults))
    sampler = ProcessSampler(settings)
    with SwarmRun(config_path, scenario, options, overrides=overrides) as run:
        if warn is not None:
            warn(run.warnings)
        run.start()
        run.wait_ready()
        try:
            run.fly(on_tick=lambda sim_s: sampler.tick(sim_s, run.children, run.observer.kept_bytes()))
        finally:  # the last look, before anything stops
            sampler.sample(run.sim_time_s(), run.children, run.observer.kept_bytes())
        record = run.record()
        fault_report = run.injector.report() if run.injector else []
        failures = sorted(run.failures)  # processes that died of their own accord
    out = Path(options.out_dir)
    (out / "faults.json").write_text(json.dumps(fault_report, indent=2))
    metrics = write_run_output(record, out, plots=plots)
    stats = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    report = soak_report(settings, faults, fault_report, metrics, sampler.report(), stats, len(scenario.vehicles))
    report["failed"] = failures
    (out / "soak.json").write_text(json.dumps(report, indent=2))
    return report, metrics


__all__ = ["FD_GROWTH", "GROWTH_FRACTION", "GROWTH_MIB", "HOST_BEHIND_FRACTION", "ProcessSampler", "SOAK_FAULTS",
           "SoakSettings", "TAIL_SAMPLES", "deadlines", "draw_faults", "fly_soak", "kind_of", "read_process",
           "soak_report"]
