"""Multi-process swarm benchmarks: real-time factor, largest real-time swarm, agent latency, memory.

    .venv/bin/python -m benchmarks.bench_swarm rtf [--speedups 1 2 3 4]
    .venv/bin/python -m benchmarks.bench_swarm realtime [--sizes 8 16 20 24 28 32]
    ... [--set agent.realtime_priority=10]   # any scenario override, for every run
    ... [--aircraft-per-sitl 10] [--set agent.peer_area_cell_m=1600]   # the large-swarm layout

``rtf`` flies paper8 (8 SITL + 8 agent processes, 20 Hz control) for 60 simulated seconds at each
speed-up and reports the factor reached, the agents' deadline misses and telemetry-to-setpoint
latency, and each process's memory. ``realtime`` flies N small fixed-wings (12 m/s, 45 deg bank,
on a 1.5 km grid) at speed-up 1 for 30 s and reports the share of missed control deadlines: the
largest N below 1 % is the largest swarm this machine runs in real time. Missed are the ticks
whose setpoint came more than a period after their telemetry and the positions skipped while
commanding; those skipped before (``before``: a backlog the hosted agents read at their first
turn, having started one by one while their SITLs streamed) lost no control period. Of the missed,
``bunched`` are positions skipped because the SITL sent them closer than a period apart (it fell
behind, and the agent read them within a period of finding its link empty), not because the
agent was late. Both print the CPU the run's processes used (100 % = one core), per aircraft by
part (its SITL's share, its agent's share, the launcher's: observer and recording), the
busiest agent process's loop thread (``loop``: near 100 % of a core it cannot keep up, whatever
the other core has free), and the share the hypervisor stole from this VM meanwhile.
``--agents-per-process K`` flies the shared layout.

This VM's speed moves by a third within an hour with no code changed (docs/performance.md), so
both also print, before the first run and after the last, the machine's reference: the CPU time
of one signed MAVLink GLOBAL_POSITION_INT packed and parsed by pymavlink, the work that is a
third of a SITL's and an agent's. Figures of different hours compare only at like references.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

from sim_bridge.swarm.launcher import SwarmRun
from sim_bridge.swarm.options import SwarmOptions
from swarm_agent.config.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
UAV_TYPES = (ROOT / "config" / "sitl_headon.toml").read_text().split("[swarm]", 1)[1].split("[[vehicles]]", 1)[0]


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def cpu_s(pid: int, main_thread: bool = False) -> float:
    """User + system CPU seconds of a process, all its threads (or its main thread alone: an
    agent process's control loop)."""
    try:
        fields = Path(f"/proc/{pid}/task/{pid}/stat" if main_thread else f"/proc/{pid}/stat").read_text(
        ).rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def steal_ticks() -> tuple[int, int]:
    """(stolen, total) CPU ticks of the machine so far: the hypervisor's share on a shared VM."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return fields[7], sum(fields[:8])


def fly(config: Path, speedup: float, duration_s: float, out: Path, overrides=(), aircraft_per_sitl: int = 1,
        agents_per_process: int = 1, mavlink_signing: bool = True) -> dict:
    scenario = load_scenario(config, list(overrides))
    options = SwarmOptions(out_dir=out, speedup=speedup, duration_s=duration_s, progress=False,
                           aircraft_per_sitl=aircraft_per_sitl, agents_per_process=agents_per_process,
                           mavlink_signing=mavlink_signing)
    run = SwarmRun(config, scenario, options, overrides=list(overrides))
    memory: dict[str, float] = {}

    def sample_memory():
        while not stop.is_set():
            for child in run.children:
                value = rss_mb(child.proc.pid)
                if value is not None:
                    memory[child.name] = max(memory.get(child.name, 0.0), value)
            stop.wait(1.0)

    stop = threading.Event()
    with run:
        run.start()
        run.wait_ready()
        sampler = threading.Thread(target=sample_memory, daemon=True)
        sampler.start()
        cpu0, launcher0, wall0 = {c.name: cpu_s(c.proc.pid) for c in run.children}, time.process_time(), time.monotonic()
        loop0 = {c.name: cpu_s(c.proc.pid, main_thread=True) for c in run.children if c.name.startswith("agent")}
        steal0 = steal_ticks()
        run.fly()
        cpu1, launcher1, wall1 = {c.name: cpu_s(c.proc.pid) for c in run.children}, time.process_time(), time.monotonic()
        loop1 = {c.name: cpu_s(c.proc.pid, main_thread=True) for c in run.children if c.name in loop0}
        steal1 = steal_ticks()
        stop.set()
    wall = wall1 - wall0
    cpu_share = (sum(cpu1[k] - cpu0[k] for k in cpu1) + launcher1 - launcher0) / wall
    by_part = {part: 100.0 * sum(cpu1[k] - cpu0[k] for k in cpu1 if k.startswith(part)) / wall / len(scenario.vehicles)
               for part in ("sitl", "agent")}
    by_part["launcher"] = 100.0 * (launcher1 - launcher0) / wall / len(scenario.vehicles)
    stats = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    timing = [s["timing"] for s in stats if s["timing"].get("ticks")]
    ticks = sum(t["ticks"] for t in timing)
    misses = sum(t["deadline_misses"] for t in timing)
    # control periods lost: positions skipped while commanding (a backlog read before engaging,
    # as the hosted agents start one by one while their SITLs stream, is none)
    skipped = sum(s["counters"].get("samples_skipped_commanding", 0) for s in stats)
    skipped_before = sum(s["counters"].get("samples_skipped", 0) for s in stats) - skipped
    bunched = sum(s["counters"].get("samples_arrived_together", 0) for s in stats)
    expected = duration_s * len(scenario.vehicles) * run.agent_settings.control_rate_hz
    return {
        "n": len(scenario.vehicles),
        "speedup": speedup,
        "rtf": duration_s / run.wall_time_s,
        "cpu_percent": 100.0 * cpu_share,
        "cpu_per_aircraft": by_part,  # % of a core per aircraft: SITL, agent, launcher (observer, recording)
        # % of a core the busiest agent process's loop thread took: near 100 %, that thread is the limit
        "busiest_loop_percent": 100.0 * max((loop1[k] - loop0[k] for k in loop1), default=0.0) / wall,
        "steal_percent": 100.0 * (steal1[0] - steal0[0]) / max(steal1[1] - steal0[1], 1),
        "ticks": ticks,
        "missed_share": (misses + skipped) / max(expected, 1),
        "bunched_share": bunched / max(expected, 1),  # of the missed: positions the SITL sent bunched
        "skipped_before_commanding": skipped_before,
        "latency_ms_p50": statistics.median(t["latency_ms_p50"] for t in timing),
        "latency_ms_p99": max(t["latency_ms_p99"] for t in timing),
        "sitl_rss_mb": statistics.median(v for k, v in memory.items() if k.startswith("sitl")),
        "agent_rss_mb": statistics.median(v for k, v in memory.items() if k.startswith("agent")),
    }


def grid_scenario(n: int, path: Path) -> Path:
    side = math.ceil(math.sqrt(n))
    vehicles = []
    for k in range(n):
        x, y = (k % side) * 1500.0, (k // side) * 1500.0
        heading = 0.0 if (k // side) % 2 == 0 else 3.0
        vx = 6.0 if heading == 0.0 else -6.0
        vehicles.append(
            f"[[vehicles]]\nid = {k + 1}\ntype = \"uav\"\ninitial_heading_rad = {heading}\n"
            f"trajectory = {{ kind = \"line\", start_m = [{x}, {y}], velocity_m_s = [{vx}, 0.0] }}\n"
        )
    path.write_text(
        f"[scenario]\nname = \"grid{n}\"\nduration_s = 30.0\nstep_s = 0.05\n\n"
        f"[agent]\nswarm_id = \"grid{n}\"\n\n[swarm]{UAV_TYPES}\n" + "\n".join(vehicles)
    )
    return path


def machine_reference_us(messages: int = 5000) -> float:
    """CPU microseconds (this thread) per signed GLOBAL_POSITION_INT packed and parsed with
    pymavlink, the best of three rounds of ``messages``."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    key = bytes(range(32))
    sender, receiver = mavlink.MAVLink(None, srcSystem=1), mavlink.MAVLink(None, srcSystem=250)
    sender.signing.secret_key = receiver.signing.secret_key = key
    sender.signing.sign_outgoing = True
    best = math.inf
    for _ in range(3):
        start = time.thread_time()
        for k in range(messages):
            sender.signing.timestamp += 1
            msg = sender.global_position_int_encode(k, 473977000, 85455000, 584000, 100000, 1200, -300, 0, 9000)
            receiver.parse_buffer(msg.pack(sender))
        best = min(best, (time.thread_time() - start) / messages * 1e6)
    return best


def row(r: dict) -> str:
    part = r["cpu_per_aircraft"]
    return (f"{r['n']:>4} {r['speedup']:>7.1f} {r['rtf']:>6.2f} {100 * r['missed_share']:>8.2f}% "
            f"{100 * r['bunched_share']:>7.2f}% "
            f"{r['latency_ms_p50']:>9.2f} {r['latency_ms_p99']:>9.2f} {r['sitl_rss_mb']:>8.0f} "
            f"{r['agent_rss_mb']:>9.0f} "
            f"{r['cpu_percent']:>6.0f}% {part['sitl']:>5.2f}% {part['agent']:>6.2f}% {part['launcher']:>5.2f}% "
            f"{r['busiest_loop_percent']:>5.0f}% {r['steal_percent']:>6.1f}% {r['skipped_before_commanding']:>7d}")


HEADER = (f"{'N':>4} {'speedup':>7} {'RTF':>6} {'missed':>9} {'bunched':>8} {'lat p50ms':>9} {'lat p99ms':>9} "
          f"{'SITL MB':>8} {'agent MB':>9} {'CPU':>7} {'/SITL':>6} {'/agent':>7} {'/obs':>6} {'loop':>6} {'stolen':>7} "
          f"{'before':>7}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    rtf = sub.add_parser("rtf")
    rtf.add_argument("--speedups", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0])
    rtf.add_argument("--duration", type=float, default=60.0)
    realtime = sub.add_parser("realtime")
    realtime.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 20, 24, 28, 32])
    for p in (rtf, realtime):
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="scenario override for every run, e.g. agent.realtime_priority=10")
        p.add_argument("--aircraft-per-sitl", type=int, default=1, help="aircraft sharing a SITL process")
        p.add_argument("--agents-per-process", type=int, default=1, help="agents sharing a process")
        p.add_argument("--no-mavlink-signing", dest="mavlink_signing", action="store_false",
                       help="agents and SITLs unsigned, as before swarm runs keyed them (its cost)")
    args = parser.parse_args()
    print(f"machine reference: {machine_reference_us():.1f} us per signed MAVLink message packed and parsed",
          flush=True)
    print(HEADER, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        if args.what == "rtf":
            for k in args.speedups:
                print(row(fly(ROOT / "config" / "paper8.toml", k, args.duration, Path(tmp) / f"rtf{k}", args.set,
                              args.aircraft_per_sitl, args.agents_per_process, args.mavlink_signing)), flush=True)
        else:
            for n in args.sizes:
                config = grid_scenario(n, Path(tmp) / f"grid{n}.toml")
                print(row(fly(config, 1.0, 30.0, Path(tmp) / f"grid{n}", args.set, args.aircraft_per_sitl,
                              args.agents_per_process, args.mavlink_signing)), flush=True)
                time.sleep(2.0)
    print(f"machine reference after: {machine_reference_us():.1f} us", flush=True)


if __name__ == "__main__":
    main()
