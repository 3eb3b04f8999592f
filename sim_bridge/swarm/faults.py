"""Faults injected into a swarm run (``swarm-sim run --fault SPEC``), and what they did.

A spec is ``kind:target@time[+duration]``, times in simulated seconds from the run's epoch:

    kill:agent-3@20          SIGKILL vehicle 3's agent; its aircraft flies on, uncommanded
    kill:agent-3@20+10       the same, and a new agent started for it 10 s later (it rejoins)
    kill:sitl-3@20           SIGKILL the SITL process flying vehicle 3 (and any aircraft it shares)
    freeze:agent-3@20+10     SIGSTOP the agent, SIGCONT it 10 s later
    freeze:sitl-3@20+2       the same for the SITL flying vehicle 3
    cut:agent-3@20+10        vehicle 3's peer link goes dead for 10 s: it hears no peer, none hears it
                             (the simulated radio of every agent)
    restart:router@20        stop the run's router (``--zenoh-router``) and start it again
    starve:core@20+10        a process spinning on core 0 for 10 s, at the agents' priority
    skew:sitl-3@20+10=5      vehicle 3's autopilot reports a UTC 5 s ahead for 10 s (a GPS time
                             fault): its agent's time base, and the time on its states, jump

The injector acts from the launcher's loop (every 0.1 s of wall time; a skew and a cut are
handed at launch to the SITL and to the agents' simulated radios, which apply them on time); ``report()`` lists when
each fault was applied and, where there is one, when the swarm was whole again (recovery).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from dataclasses import dataclass

from swarm_agent.config.errors import ConfigError, Violation

KINDS = {"kill": ("agent", "sitl"), "freeze": ("agent", "sitl"), "cut": ("agent",), "restart": ("router",),
         "starve": ("core",), "skew": ("sitl",)}
NEEDS_DURATION = ("freeze", "cut", "starve", "skew")
_SPEC = re.compile(r"^(?P<kind>[a-z]+):(?P<target>[a-z]+)(?:-(?P<id>[1-9][0-9]*))?@(?P<at>[0-9.]+)"
                   r"(?:\+(?P<duration>[0-9.]+))?(?:=(?P<value>-?[0-9.]+))?$")


@dataclass(frozen=True)
class Fault:
    kind: str
    target: str  # "agent", "sitl", "router", "core"
    vehicle_id: int | None
    at_s: float
    duration_s: float | None
    value: float | None = None  # skew: seconds the clock is off


    @property
    def spec(self) -> str:
        who = self.target if self.vehicle_id is None else f"{self.target}-{self.vehicle_id}"
        tail = "" if self.duration_s is None else f"+{self.duration_s:g}"
        value = "" if self.value is None else f"={self.value:g}"
        return f"{self.kind}:{who}@{self.at_s:g}{tail}{value}"

    @property
    def end_s(self) -> float:
        return self.at_s + (self.duration_s or 0.0)


# Spins on core 0 until killed, or until the launcher that started it is gone (it is then
# another process's child), so that no spinner outlives a launcher killed outright.
_SPINNER = """
import os, sys
os.sched_setaffinity(0, {0})
launcher = int(sys.argv[1])
while os.getppid() == launcher:
    for _ in range(100_000):
        pass
"""


def parse_fault(spec: str, vehicle_ids) -> Fault:
    """A ``kind:target@time[+duration]`` spec, checked against the scenario's vehicles."""
    where = f"--fault {spec!r}"
    m = _SPEC.match(spec)
    if m is None:
        raise ConfigError([Violation("fault_spec", f"{where}: expected kind:target@time[+duration], "
                                                   f"e.g. kill:agent-3@20 or freeze:agent-3@20+10")], "swarm run")
    kind, target = m["kind"], m["target"]
    problems = []
    if kind not in KINDS:
        problems.append(Violation("fault_kind", f"{where}: kind one of {sorted(KINDS)}, got {kind!r}"))
    elif target not in KINDS[kind]:
        problems.append(Violation("fault_target", f"{where}: {kind} takes {' or '.join(KINDS[kind])}, got {target!r}"))
    vid = int(m["id"]) if m["id"] else None
    if target in ("agent", "sitl") and vid not in set(vehicle_ids):
        problems.append(Violation("fault_target", f"{where}: {target}-<id> of a vehicle of the scenario "
                                                  f"({sorted(vehicle_ids)}), got {m['id']}"))
    elif target not in ("agent", "sitl") and vid is not None:
        problems.append(Violation("fault_target", f"{where}: {target} takes no vehicle id"))
    try:
        at = float(m["at"])
        duration = float(m["duration"]) if m["duration"] else None
        value = float(m["value"]) if m["value"] else None
    except ValueError:
        at, duration, value = -1.0, None, None
        problems.append(Violation("fault_time", f"{where}: times are seconds, e.g. @20+10"))
    if (kind == "skew") != (value is not None) or value == 0.0:
        problems.append(Violation("fault_value", f"{where}: skew, and only skew, takes =SECONDS (not 0)"))
    if kind in NEEDS_DURATION and not duration:
        problems.append(Violation("fault_duration", f"{where}: {kind} needs +duration > 0"))
    elif kind not in NEEDS_DURATION and duration is not None and (kind, target) != ("kill", "agent"):
        problems.append(Violation("fault_duration", f"{where}: {kind} takes no duration (kill:agent-<id> takes "
                                                    "one: the agent restarted after it)"))
    if problems:
        raise ConfigError(problems, "swarm run")
    return Fault(kind, target, vid, at, duration, value)


def check_faults(faults: list[Fault], *, router: bool, duration_s: float, agents_per_process: int = 1) -> None:
    problems = []
    for f in faults:
        if f.target == "router" and not router:
            problems.append(Violation("fault_target", f"--fault {f.spec!r}: the run has no router (--zenoh-router)"))
        if f.target == "agent" and f.kind in ("kill", "freeze") and agents_per_process > 1:
            problems.append(Violation("fault_target", f"--fault {f.spec!r}: an agent is killed or frozen with its "
                                                      "process, which holds others with --agents-per-process > 1"))
        if f.end_s >= duration_s:
            problems.append(Violation("fault_time", f"--fault {f.spec!r}: ends at {f.end_s:g} s, after the run's "
                                                    f"{duration_s:g} s"))
    if problems:
        raise ConfigError(problems, "swarm run")


def clock_skews(faults: list[Fault], vehicle_ids) -> list[str]:
    """The ``skew`` faults on ``vehicle_ids`` as their SITL's ``--clock-skew`` arguments."""
    out = []
    for f in faults:
        if f.kind == "skew" and f.vehicle_id in vehicle_ids:
            out += ["--clock-skew", f"{f.vehicle_id},{f.at_s:g},{f.end_s:g},{f.value:g}"]
    return out


def radio_outages(faults: list[Fault]) -> list[str]:
    """The ``cut`` faults as the simulated agent's ``--radio-outage`` values."""
    return [f"{f.vehicle_id}:{f.at_s:g}+{f.duration_s:g}" for f in faults if f.kind == "cut"]


class FaultInjector:
    """Applies a run's faults at their simulated times; ``run`` is the ``SwarmRun``."""

    def __init__(self, faults: list[Fault], run):
        self.faults = sorted(faults, key=lambda f: f.at_s)
        self.run = run
        self.applied: dict[Fault, float] = {}
        self.ended: dict[Fault, float] = {}
        self.recovered: dict[Fault, float] = {}
        self._starving: dict[Fault, subprocess.Popen] = {}
        self._frozen: dict[Fault, object] = {}  # fault -> the stopped child
        self.expected_exits: set[str] = set()  # children a fault killed: not failures of the run

    def tick(self, sim_s: float) -> None:
        for f in self.faults:
            if f not in self.applied and sim_s >= f.at_s:
                self._apply(f)
                self.applied[f] = sim_s
            if f in self.applied and f not in self.ended and f.duration_s is not None and sim_s >= f.end_s:
                self._end(f)
                self.ended[f] = sim_s
            since = self.ended.get(f, self.applied.get(f) if f.kind == "restart" else None)
            if since is not None and f not in self.recovered and self._whole(since, f):
                self.recovered[f] = sim_s

    def _child(self, f: Fault):
        if f.target == "agent":
            return self.run.agent_child(f.vehicle_id)
        if f.target == "sitl":
            return self.run.sitl_child(f.vehicle_id)
        return self.run.router_child()

    def _apply(self, f: Fault) -> None:
        print(f"fault: {f.spec} at {f.at_s:g} s", file=sys.stderr, flush=True)
        if f.kind == "kill":
            child = self._child(f)
            self.expected_exits.add(child.name)
            os.killpg(child.proc.pid, signal.SIGKILL)
        elif f.kind == "freeze":
            child = self._frozen[f] = self._child(f)
            os.killpg(child.proc.pid, signal.SIGSTOP)
        elif f.kind == "restart":
            self.expected_exits.add(self.run.restart_router())
        elif f.kind == "starve":
            self._starving[f] = subprocess.Popen([sys.executable, "-c", _SPINNER, str(os.getpid())])

    def _end(self, f: Fault) -> None:
        if f.kind == "kill":  # a kill with a duration: an agent started again for the aircraft
            print(f"fault: {f.spec}: agent {f.vehicle_id} restarted at {f.end_s:g} s", file=sys.stderr, flush=True)
            self.run.restart_agent(f.vehicle_id)
        elif f.kind == "freeze":
            os.killpg(self._frozen.pop(f).proc.pid, signal.SIGCONT)
        elif f.kind == "starve":
            proc = self._starving.pop(f)
            proc.kill()
            proc.wait(5)

    def _whole(self, since_s: float, fault: Fault) -> bool:
        """Recovered from ``fault``: every aircraft still flown by an agent, and under no other
        fault now, shares states newer than ``since_s`` that say its agent commands. A killed agent
        (until it is restarted) or SITL has no recovery: its aircraft stays a ghost to the others
        (or is gone)."""
        return self.run.commanding_since(since_s, exclude=self.absent_vehicles() | self._agentless()
                                         | self._under_other_faults(fault))

    def _agentless(self) -> set[int]:
        """Vehicles whose agent (or SITL) a fault killed and has not restarted."""
        return {f.vehicle_id for f in self.applied if f.kind == "kill" and f not in self.ended}

    def _under_other_faults(self, fault: Fault) -> set[int]:
        """The vehicles another fault of one aircraft holds now (a freeze, a cut, a skew)."""
        return {f.vehicle_id for f in self.applied if f is not fault and f.vehicle_id is not None
                and f.duration_s is not None and f not in self.ended}

    def absent_vehicles(self) -> set[int]:
        """Vehicles whose SITL a fault has killed, or holds frozen now: no truth comes from them."""
        out: set[int] = set()
        for f in self.applied:
            if f.target == "sitl" and (f.kind == "kill" or f in self._frozen):
                out |= self.run.sitl_group(f.vehicle_id)
        return out

    def stop(self) -> None:
        for child in self._frozen.values():
            try:
                os.killpg(child.proc.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        self._frozen.clear()
        for proc in self._starving.values():
            proc.kill()
            proc.wait(5)
        self._starving.clear()

    def report(self) -> list[dict]:
        out = []
        for f in self.faults:
            applied, ended, recovered = self.applied.get(f), self.ended.get(f), self.recovered.get(f)
            since = ended if ended is not None else applied
            out.append({"spec": f.spec, "applied_s": applied, "ended_s": ended, "recovered_s": recovered,
                        "recovery_s": None if recovered is None or since is None else recovered - since})
        return out


__all__ = ["Fault", "FaultInjector", "KINDS", "check_faults", "clock_skews", "parse_fault", "radio_outages"]
