"""The head-on encounter of two 22 m/s ArduPlanes in a steady crosswind, on the real firmware
(SIM_WIND_SPD / SIM_WIND_DIR) and on our SITL: separation, tracking and how well the aircraft
turns at the course rate the controller asks for: calm, in a wind of 30 % of the airspeed, and
in that wind with turbulence.

    python -m benchmarks.wind [--arduplane PATH] [--out DIR] [--wind M_S] [--turbulence M_S] [--duration S]

Each run is ``swarm-sim run config/arduplane_headon2.toml`` at speed-up 10 with ``[sitl]
wind_speed_m_s``, ``wind_from_deg = 0`` (from the north: across both tracks) and
``wind_turbulence_m_s`` (SIM_WIND_TURB).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "config" / "arduplane_headon2.toml"
SPEEDUP = 10.0


def fly(autopilot: str, wind_m_s: float, turbulence_m_s: float, duration_s: float, out: Path, arduplane: Path) -> dict:
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", str(SCENARIO), "--out", str(out), "--speedup", f"{SPEEDUP:g}",
           "--duration", f"{duration_s:g}", "--no-progress", "--autopilot", autopilot,
           "--set", f"sitl.wind_speed_m_s={wind_m_s:g}", "--set", "sitl.wind_from_deg=0",
           "--set", f"sitl.wind_turbulence_m_s={turbulence_m_s:g}"]
    if autopilot == "arduplane":
        cmd += ["--arduplane", str(arduplane)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{autopilot}, wind {wind_m_s:g} m/s, turbulence {turbulence_m_s:g} m/s, exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    m = json.loads((out / "metrics.json").read_text())
    agents = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    rms = [a["turn_rate_tracking"]["rms_rad_s"] for a in agents if a["turn_rate_tracking"]["rms_rad_s"] is not None]
    return {
        "autopilot": autopilot, "wind_m_s": wind_m_s, "turbulence_m_s": turbulence_m_s,
        "min_vehicle_distance_m": m["min_vehicle_distance_m"], "min_aux_distance_m": m["min_aux_distance_m"],
        "separation_violations": m["separation_violations"],
        "max_aux_offset_m": max(v["max_aux_offset_m"] for v in m["vehicles"]),
        "r_b_m": m["vehicles"][0]["r_b_m"],
        "peak_tracking_error_m": max(v["peak_tracking_error_m"] for v in m["vehicles"]),
        "turn_rate_tracking_rms_rad_s": max(rms) if rms else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arduplane", type=Path, default=ROOT / "../shared/ardupilot/arduplane")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--wind", type=float, default=0.3 * 22.0, help="m/s (default 30 %% of the 22 m/s airspeed)")
    p.add_argument("--turbulence", type=float, default=2.0, help="SIM_WIND_TURB, m/s (default 2)")
    p.add_argument("--duration", type=float, default=600.0, help="simulated seconds of each run")
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="wind-"))
    rows = []
    for autopilot in ("arduplane", "ours"):
        for wind, turbulence in ((0.0, 0.0), (args.wind, 0.0), (args.wind, args.turbulence)):
            print(f"{autopilot}, wind {wind:g} m/s, turbulence {turbulence:g} m/s ...", flush=True)
            rows.append(fly(autopilot, wind, turbulence, args.duration, out / f"{autopilot}-{wind:g}-{turbulence:g}",
                            args.arduplane.resolve()))
    print("| autopilot | wind (m/s) | turbulence (m/s) | min separation (m) | min aux distance (m) | largest aircraft–aux (m) | r_B (m) "
          "| peak tracking error (m) | turn-rate tracking rms (rad/s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['autopilot']} | {r['wind_m_s']:g} | {r['turbulence_m_s']:g} | {r['min_vehicle_distance_m']:.0f} | {r['min_aux_distance_m']:.0f} "
              f"| {r['max_aux_offset_m']:.0f} | {r['r_b_m']:.0f} | {r['peak_tracking_error_m']:.0f} "
              f"| {r['turn_rate_tracking_rms_rad_s']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
