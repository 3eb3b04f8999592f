"""The agent processes of a swarm run: how aircraft are grouped into them, and their command lines.

One builder serves every backend: the launcher on one machine and each node of a cluster
(sim_bridge/cluster/node.py) start the same commands, only with their own paths.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sim_bridge.swarm.faults import radio_outages
from sim_bridge.swarm.mavlink_keys import key_path
from sim_bridge.swarm.options import SwarmOptions
from sim_bridge.swarm.sitl_command import process_name
from swarm_agent.security.tls import vehicle_name


def agent_groups(ids: Sequence[int], per_process: int) -> list[list[int]]:
    """The vehicle ids of each agent process, in id order, ``per_process`` at most each."""
    ids = sorted(ids)
    return [ids[i:i + per_process] for i in range(0, len(ids), per_process)]


def agents_session_name(group: Sequence[int], per_process: int) -> str:
    """``vehicle-<id>`` (its certificate's name) for one agent, ``agents-...`` for several."""
    return vehicle_name(group[0]) if per_process == 1 else process_name("agents", list(group))


def agent_process_name(group: Sequence[int], per_process: int) -> str:
    """``agent-<id>`` for one agent, ``agents-...`` for several: the log's and the child's name."""
    return f"agent-{group[0]}" if per_process == 1 else process_name("agents", list(group))


def agent_command(python: str, config: Path, vid: int, mavlink_url: str, zenoh_file: Path,
                  epoch_unix_s: float, stats_dir: Path, keys_dir: Path | None,
                  mavlink_keys_dir: Path | None = None) -> list[str]:
    """One agent daemon (``sim_bridge.agents.sim_agent``) flying ``vid`` over ``mavlink_url``, its
    peer-state key in ``keys_dir``, its MAVLink signing key in ``mavlink_keys_dir`` (None: none)."""
    cmd = [python, "-m", "sim_bridge.agents.sim_agent", "--config", str(config), "--vehicle", str(vid),
           "--mavlink", mavlink_url, "--zenoh", str(zenoh_file), "--mission-start", repr(epoch_unix_s),
           "--stats", str(stats_dir / f"agent-{vid}.json")]
    if keys_dir is not None:
        cmd += ["--peer-key", str(keys_dir / f"vehicle-{vid}.key"), "--peer-roster", str(keys_dir / "roster.toml")]
    if mavlink_keys_dir is not None:
        cmd += ["--signing-key-file", str(key_path(mavlink_keys_dir, vid))]
    return cmd


def agent_host_command(python: str, config: Path, endpoints: dict[int, str], zenoh_file: Path,
                       epoch_unix_s: float, stats_dir: Path, keys_dir: Path | None,
                       mavlink_keys_dir: Path | None = None) -> list[str]:
    """One process for the agents of ``endpoints``' vehicles: one Zenoh session, one thread
    (sim_bridge/agents/agent_host.py)."""
    cmd = [python, "-m", "sim_bridge.agents.agent_host", "--config", str(config),
           *(a for vid, url in sorted(endpoints.items()) for a in ("--agent", f"{vid}={url}")),
           "--zenoh", str(zenoh_file), "--mission-start", repr(epoch_unix_s), "--stats-dir", str(stats_dir)]
    if keys_dir is not None:
        cmd += ["--peer-keys", str(keys_dir), "--peer-roster", str(keys_dir / "roster.toml")]
    if mavlink_keys_dir is not None:
        cmd += ["--mavlink-keys", str(mavlink_keys_dir)]
    return cmd


def agent_options(options: SwarmOptions, overrides: Sequence[str]) -> list[str]:
    """What every agent process is told besides its vehicles: overrides, radio, outages."""
    cmd = []
    for item in overrides:
        cmd += ["--set", item]
    for flag, value in (("--loss", options.loss), ("--latency", options.latency_ms), ("--jitter", options.jitter_ms),
                        ("--seed", options.seed)):
        if value is not None:
            cmd += [flag, str(value)]
    for outage in radio_outages(list(options.faults)):
        cmd += ["--radio-outage", outage]
    return cmd
