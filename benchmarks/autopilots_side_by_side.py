"""The real-size ArduPlane scenarios flown by the real firmware and by our SITL, side by side.

    python -m benchmarks.autopilots_side_by_side --arduplane PATH --out DIR [--scenario NAME:SPEEDUP ...]

Each scenario is flown with ``swarm-sim run`` on each autopilot at the speed-up given (default:
``arduplane_headon2`` at 10, ``arduplane_crossing4`` at 5), one after the other; the table reads
each run's ``metrics.json`` and the agents' statistics. CPU is the whole run's (launcher, agents,
autopilots), from the children's resource usage.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.firmware_option import add_arduplane_option, arduplane_path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIOS = ("arduplane_headon2:10", "arduplane_crossing4:5")


def fly(scenario: str, autopilot: str, speedup: float, out: Path, arduplane: Path) -> dict:
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", str(ROOT / "config" / f"{scenario}.toml"), "--out", str(out),
           "--speedup", f"{speedup:g}", "--no-progress", "--autopilot", autopilot]
    if autopilot == "arduplane":
        cmd += ["--arduplane", str(arduplane)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.monotonic() - wall0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{scenario} on {autopilot} exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    m = json.loads((out / "metrics.json").read_text())
    agents = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    tracking = [a["turn_rate_tracking"]["rms_rad_s"] for a in agents if a["turn_rate_tracking"]["rms_rad_s"] is not None]
    return {
        "scenario": scenario, "autopilot": autopilot, "speedup": speedup,
        "min_vehicle_distance_m": m["min_vehicle_distance_m"], "safe_distance_m": m["params"]["r_m"],
        "min_aux_distance_m": m["min_aux_distance_m"], "r_alpha_m": m["params"]["r_alpha_m"],
        "max_aux_offset_m": max(v["max_aux_offset_m"] for v in m["vehicles"]), "r_b_m": m["vehicles"][0]["r_b_m"],
        "peak_tracking_error_m": max(v["peak_tracking_error_m"] for v in m["vehicles"]),
        "final_tracking_error_m": max(v["final_tracking_error_m"] for v in m["vehicles"]),
        "converged": f"{sum(v['converged'] for v in m['vehicles'])}/{len(m['vehicles'])}",
        "max_turn_rate_rad_s": max(v["max_abs_turn_rate_rad_s"] for v in m["vehicles"]),
        "turn_rate_tracking_rms_rad_s": max(tracking) if tracking else None,
        "violations": m["separation_violations"] + m["aux_violations"],
        "duration_s": m["duration_s"], "run_wall_s": wall, "realtime_factor": m["realtime_factor"],
        "cpu_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
        "autopilot_version": m["autopilot"].get("version"),
    }


ROWS = (
    ("min vehicle distance (r)", lambda r: f"{r['min_vehicle_distance_m']:.0f} m ({r['safe_distance_m']:.0f})"),
    ("min auxiliary distance (r_alpha)", lambda r: f"{r['min_aux_distance_m']:.0f} m ({r['r_alpha_m']:.0f})"),
    ("largest aircraft-to-auxiliary distance (r_B)", lambda r: f"{r['max_aux_offset_m']:.0f} m ({r['r_b_m']:.0f})"),
    ("peak / final tracking error", lambda r: f"{r['peak_tracking_error_m']:.0f} / {r['final_tracking_error_m']:.0f} m"),
    ("back on track", lambda r: r["converged"]),
    ("largest turn rate (omega_bar 0.458)", lambda r: f"{r['max_turn_rate_rad_s']:.3f} rad/s"),
    ("turn-rate tracking, rms (worst agent)", lambda r: f"{r['turn_rate_tracking_rms_rad_s']:.3f} rad/s"),
    ("violations", lambda r: str(r["violations"])),
    ("simulated / wall (speed-up)", lambda r: f"{r['duration_s']:.0f} s / {r['run_wall_s']:.0f} s (x{r['realtime_factor']:.1f})"),
    ("CPU (whole run)", lambda r: f"{r['cpu_s']:.0f} s"),
)


def table(results: list[dict]) -> str:
    header = "| | " + " | ".join(f"{r['scenario']}, {'ArduPlane ' + (r['autopilot_version'] or '') if r['autopilot'] == 'arduplane' else 'our SITL'}"
                                  for r in results) + " |"
    lines = [header, "|---" * (len(results) + 1) + "|"]
    for name, cell in ROWS:
        lines.append(f"| {name} | " + " | ".join(cell(r) for r in results) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arduplane_option(p)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--scenario", action="append", metavar="NAME:SPEEDUP")
    args = p.parse_args(argv)
    binary = arduplane_path(p, args)
    results = []
    for item in args.scenario or DEFAULT_SCENARIOS:
        name, _, speedup = item.partition(":")
        for autopilot in ("arduplane", "ours"):
            results.append(fly(name, autopilot, float(speedup or 10), args.out / f"{name}-{autopilot}", binary))
            print(f"{name} on {autopilot}: done in {results[-1]['run_wall_s']:.0f} s", file=sys.stderr, flush=True)
    (args.out / "side_by_side.json").write_text(json.dumps(results, indent=2))
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
