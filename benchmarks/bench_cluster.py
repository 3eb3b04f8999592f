"""One swarm run on this machine and on a local Dask cluster, back to back: what spreading costs.

    .venv/bin/python -m benchmarks.bench_cluster [--config config/paper8.toml] [--nodes 2] \
        [--speedup 2] [--duration 120] [--agents-per-process 4] [--aircraft-per-sitl 4]

Both runs fly the same scenario with the same layout; the cluster's workers share this machine's
cores, so the figures show the cost of the nodes' routers, of states relayed between them and of
the Dask coordination, not the capacity more hosts would add. For each: the speed-up reached, the
agents' missed control deadlines (late ticks and skipped samples, of those expected), the
machine's CPU over the flight (100 % = one core, from /proc/stat: run it on an idle machine), the
closest approach and the closest auxiliaries; then the cluster's ratio to one machine.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from sim_bridge.cluster.run import ClusterRun
from sim_bridge.output.run_files import write_run_output
from sim_bridge.swarm.launcher import SwarmRun
from sim_bridge.swarm.options import SwarmOptions
from swarm_agent.config.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def busy_ticks() -> tuple[int, int]:
    """(busy, total) CPU ticks of the whole machine so far."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return sum(fields[:8]) - idle, sum(fields[:8])


def fly(backend: str, config: Path, out: Path, args) -> dict:
    scenario = load_scenario(config)
    options = SwarmOptions(out_dir=out, speedup=args.speedup, duration_s=args.duration, progress=False,
                           aircraft_per_sitl=args.aircraft_per_sitl, agents_per_process=args.agents_per_process,
                           backend=backend, nodes=args.nodes if backend == "dask" else None)
    run = (ClusterRun if backend == "dask" else SwarmRun)(config, scenario, options)
    with run:
        run.start()
        run.wait_ready()
        busy0, total0 = busy_ticks()
        run.fly()
        busy1, total1 = busy_ticks()
        record = run.record()
    metrics = write_run_output(record, out, plots=False)
    stats = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    late = sum(s["timing"].get("deadline_misses", 0) for s in stats)
    skipped = sum(s["counters"].get("samples_skipped", 0) for s in stats)
    expected = args.duration * len(scenario.vehicles) * run.agent_settings.control_rate_hz
    return {"backend": backend, "speedup": metrics["realtime_factor"], "missed": (late + skipped) / expected,
            "cpu_percent": 100.0 * os.cpu_count() * (busy1 - busy0) / max(total1 - total0, 1),
            "min_vehicle_m": metrics["min_vehicle_distance_m"], "min_aux_m": metrics["min_aux_distance_m"],
            "violations": metrics["separation_violations"] + metrics["aux_violations"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "config" / "paper8.toml")
    p.add_argument("--nodes", type=int, default=2)
    p.add_argument("--speedup", type=float, default=2.0)
    p.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    p.add_argument("--agents-per-process", type=int, default=4)
    p.add_argument("--aircraft-per-sitl", type=int, default=4)
    args = p.parse_args()
    print(f"{'backend':>8} {'speed-up':>9} {'missed':>8} {'CPU':>6} {'min dist m':>11} {'min aux m':>10} {'violations':>10}")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "dask"):
            r = rows[backend] = fly(backend, args.config, Path(tmp) / backend, args)
            print(f"{backend:>8} {r['speedup']:>9.2f} {100 * r['missed']:>7.2f}% {r['cpu_percent']:>5.0f}% "
                  f"{r['min_vehicle_m']:>11.2f} {r['min_aux_m']:>10.2f} {r['violations']:>10}", flush=True)
            time.sleep(2.0)
    local, dask = rows["local"], rows["dask"]
    print(f"cluster / one machine: CPU {dask['cpu_percent'] / local['cpu_percent']:.2f}x, "
          f"speed-up {dask['speedup'] / local['speedup']:.2f}x, missed {100 * dask['missed']:.2f} % "
          f"vs {100 * local['missed']:.2f} %")


if __name__ == "__main__":
    main()
