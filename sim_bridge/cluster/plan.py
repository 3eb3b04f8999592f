"""What each node of a cluster run is given: its aircraft, and everything its processes read.

A node shares no file system with the launcher. It gets the scenario as one self-contained TOML
text (bases merged, ``--set`` overrides applied, mission files carried beside it) and the peer
keys of its own aircraft only, and writes them in a private directory of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from swarm_agent.config.scenario import AUTOPILOT_MISSION, apply_overrides, read_scenario_toml

SCENARIO_FILE = "scenario.toml"
MISSION_DIR = "missions"


@dataclass(frozen=True)
class NodePlan:
    """One node's share of a run."""

    index: int  # 0 starts the first router; the others' routers connect to it
    run_key: str  # names the run's coordination channels on the scheduler
    vehicle_ids: tuple[int, ...]
    scenario_toml: str  # self-contained (portable_scenario)
    files: dict[str, bytes] = field(default_factory=dict)  # name relative to the node's directory -> content
    secret_files: tuple[str, ...] = ()  # of ``files``: written readable by the owner only
    aircraft_per_sitl: int = 1
    agents_per_process: int = 1
    speedup: float = 1.0
    authenticated: bool = False  # the run signs peer states: keys/ holds this node's keys and the roster
    mavlink_signing: bool = False  # the run signs MAVLink: mavlink/ holds this node's aircraft's keys
    agent_args: tuple[str, ...] = ()  # radio options every agent process is given
    start_timeout_s: float = 60.0  # wall seconds for the router, the epoch and the SITLs
    launcher_silence_s: float = 30.0  # wall seconds without the launcher's heartbeat before the node stops


def place(vehicle_ids: list[int], nodes: int) -> list[tuple[int, ...]]:
    """Aircraft on ``nodes`` nodes in id order, in blocks whose sizes differ by one at most
    (the first nodes take the larger); no node is left empty."""
    ids = sorted(vehicle_ids)
    nodes = min(nodes, len(ids))
    size, extra = divmod(len(ids), nodes)
    out, start = [], 0
    for k in range(nodes):
        end = start + size + (1 if k < extra else 0)
        out.append(tuple(ids[start:end]))
        start = end
    return out


def portable_scenario(config: Path, overrides: list[str]) -> tuple[str, dict[str, bytes]]:
    """The scenario at ``config`` with ``overrides`` as one TOML text that needs no other file
    but its missions, which it names under ``missions/``; and those missions' contents."""
    raw = read_scenario_toml(config)
    apply_overrides(raw, overrides)
    meta = raw.setdefault("scenario", {})
    meta.setdefault("name", Path(config).stem)  # otherwise named after the node's file
    files: dict[str, bytes] = {}
    for entry in raw.get("vehicles", []):
        trajectory = entry.get("trajectory")
        mission = trajectory.get("mission") if isinstance(trajectory, dict) else None
        if isinstance(mission, str) and mission != AUTOPILOT_MISSION:
            name = f"{MISSION_DIR}/vehicle-{entry.get('id')}-{Path(mission).name}"
            files[name] = Path(mission).read_bytes()
            trajectory["mission"] = name  # relative: resolved against the node's scenario file
    return tomli_w.dumps(raw), files
