"""The SITL processes of a swarm run: which aircraft each flies, its name, and its command line."""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence

from sim_bridge.sitl import launch
from sim_bridge.swarm.options import OUR_AIRSPEED_RANGE, SitlSettings
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.scenario import Scenario
from swarm_agent.core.frames import phi_to_heading_cw_from_north


def sitl_groups(scenario: Scenario, per_process: int, ids: Sequence[int] | None = None) -> list[list[int]]:
    """Vehicle ids (the scenario's, or ``ids`` of them) in SITL processes: at most ``per_process``
    each, one airspeed per process (the SITL's cruise settings are per process), in id order."""
    by_speed: dict[float, list[int]] = {}
    chosen = None if ids is None else set(ids)
    for v in sorted(scenario.vehicles, key=lambda v: v.id):
        if chosen is not None and v.id not in chosen:
            continue
        by_speed.setdefault(v.params.speed_m_s, []).append(v.id)
    return [ids[k:k + per_process] for ids in by_speed.values() for k in range(0, len(ids), per_process)]


def stream_phases(groups: Sequence[Sequence[int]]) -> list[float]:
    """Each SITL process's stream phase, a fraction of the period: spread evenly, so that the
    processes' telemetry (each sent back to back, runner.py) and the agent wake-ups it causes
    come at even intervals."""
    return [k / len(groups) for k in range(len(groups))]


def sitl_name(vids: list[int]) -> str:
    """``sitl-3`` for one aircraft, ``sitl-3-7`` for ids 3..7, else the ids joined by ``_``."""
    return process_name("sitl", vids)


def process_name(kind: str, vids: list[int]) -> str:
    """``<kind>-3`` for one aircraft, ``<kind>-3-7`` for ids 3..7, else the ids joined by ``_``."""
    if len(vids) == 1:
        return f"{kind}-{vids[0]}"
    if vids == list(range(vids[0], vids[0] + len(vids))):
        return f"{kind}-{vids[0]}-{vids[-1]}"
    return f"{kind}-" + "_".join(map(str, vids))


def sitl_command(scenario: Scenario, vids: Sequence[int], agent: AgentSettings, sitl: SitlSettings, *,
                 speedup: float, epoch_unix_s: float, observer_endpoint: str | None, zenoh_file: str | None = None,
                 endpoint: str | None = launch.FREE_LOOPBACK_ENDPOINT, tlog: str | None = None,
                 traffic_file: str | None = None, signing_key_store: str | None = None, python: str = sys.executable,
                 stream_phase: float | None = None, extra: Sequence[str] = ()) -> list[str]:
    """One SITL process flying ``vids`` (aircraft of one speed) as the scenario places them, on the
    swarm's clock (``epoch_unix_s``), each behind ``endpoint`` (None: none given), ground truth to
    the observer's Zenoh endpoint or through the Zenoh settings in ``zenoh_file`` (both None: no
    truth), telemetry logs to ``tlog`` (``{sysid}`` in it), the scenario's intruders on the ADS-B
    list from ``traffic_file`` (``sitl.adsb.write_traffic_file``), each aircraft's MAVLink signing
    key required from the file ``signing_key_store`` names (``{sysid}`` in it; None: unsigned),
    its streams at ``stream_phase`` of their periods (None: its first aircraft's)."""
    o = scenario.origin
    specs = [scenario.vehicle(vid) for vid in vids]
    v = specs[0].params.speed_m_s
    origin = f"{o.lat_deg},{o.lon_deg},{o.alt_m}"
    args = ["--count", str(len(vids))]
    for spec in specs:
        psi_deg = math.degrees(float(phi_to_heading_cw_from_north(spec.initial_heading_rad))) % 360.0
        args += ["--sysid", str(spec.id)]
        if endpoint is not None:
            args += ["--endpoint", endpoint]
        args.append(f"--start={spec.initial_position_m[0]},{spec.initial_position_m[1]},{psi_deg}")
    args += [
        f"--home={origin}", f"--swarm-origin={origin}",
        "--alt", str(agent.altitude_m), "--airspeed", str(v),
        "--airspeed-min", str(OUR_AIRSPEED_RANGE[0] * v), "--airspeed-max", str(OUR_AIRSPEED_RANGE[1] * v),
        "--bank-limit-deg", str(agent.bank_limit_deg), "--roll-tc", str(sitl.roll_tc_s),
        "--roll-delay", str(sitl.roll_delay_s), "--turn-efficiency", str(sitl.turn_efficiency),
        f"--wind={sitl.wind_speed_m_s},{sitl.wind_from_deg},{sitl.wind_turbulence_m_s}", "--loiter-radius", str(sitl.loiter_radius_m),
        "--guided-timeout", str(sitl.guided_timeout_s), "--armed",
        "--speedup", str(speedup), "--start-epoch", repr(epoch_unix_s), "--truth-rate-hz", str(sitl.truth_rate_hz),
    ]
    if zenoh_file is not None:
        args += ["--zenoh", zenoh_file, "--swarm-id", agent.swarm_id]
    elif observer_endpoint is not None:
        args += ["--truth-zenoh", "--zenoh-connect", observer_endpoint, "--swarm-id", agent.swarm_id]
    if tlog is not None:
        args += ["--tlog", tlog]
    if traffic_file is not None:
        args += ["--traffic", traffic_file]
    if signing_key_store is not None:
        args += ["--signing-key-store", signing_key_store]
    if stream_phase is not None:
        args += ["--stream-phase", repr(stream_phase)]
    return launch.command([*args, *extra], python)
