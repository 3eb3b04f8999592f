"""The head-on encounter of two 22 m/s ArduPlanes in a steady crosswind, on the real firmware
(SIM_WIND_SPD / SIM_WIND_DIR) and on our SITL: separation, tracking and how well the aircraft
turns at the course rate the controller asks for: calm, in a wind of 30 % of the airspeed, and
in that wind with turbulence; then the same encounter designed for that wind
(``config/arduplane_headon2_wind.toml``, ``swarm-sim design --wind``) in it, with turbulence.

    python -m benchmarks.wind [--arduplane PATH] [--out DIR] [--wind M_S] [--turbulence M_S] [--duration S]

Each run is ``swarm-sim run SCENARIO`` at speed-up 10 with ``[sitl]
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

from benchmarks.firmware_option import add_arduplane_option, arduplane_path

ROOT = Path(__file__).resolve().parent.parent
CALM_DESIGN = ROOT / "config" / "arduplane_headon2.toml"
WIND_DESIGN = ROOT / "config" / "arduplane_headon2_wind.toml"  # designed for 6.6 m/s
SPEEDUP = 10.0


def fly(scenario: Path, autopilot: str, wind_m_s: float, turbulence_m_s: float, duration_s: float | None, out: Path,
        arduplane: Path) -> dict:
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", str(scenario), "--out", str(out), "--speedup", f"{SPEEDUP:g}",
           "--no-progress", "--autopilot", autopilot,
           "--set", f"sitl.wind_speed_m_s={wind_m_s:g}", "--set", "sitl.wind_from_deg=0",
           "--set", f"sitl.wind_turbulence_m_s={turbulence_m_s:g}"]
    if duration_s is not None:
        cmd += ["--duration", f"{duration_s:g}"]
    if autopilot == "arduplane":
        cmd += ["--arduplane", str(arduplane)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{autopilot}, wind {wind_m_s:g} m/s, turbulence {turbulence_m_s:g} m/s, exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    m = json.loads((out / "metrics.json").read_text())
    agents = [json.loads(p.read_text()) for p in sorted((out / "logs").glob("agent-*.json"))]
    rms = [a["turn_rate_tracking"]["rms_rad_s"] for a in agents if a["turn_rate_tracking"]["rms_rad_s"] is not None]
    return {
        "design": "for the wind" if scenario == WIND_DESIGN else "calm", "autopilot": autopilot, "wind_m_s": wind_m_s, "turbulence_m_s": turbulence_m_s,
        "min_vehicle_distance_m": m["min_vehicle_distance_m"], "min_aux_distance_m": m["min_aux_distance_m"],
        "separation_violations": m["separation_violations"],
        "max_aux_offset_m": max(v["max_aux_offset_m"] for v in m["vehicles"]),
        "r_b_m": m["vehicles"][0]["r_b_m"],
        "peak_tracking_error_m": max(v["peak_tracking_error_m"] for v in m["vehicles"]),
        "turn_rate_tracking_rms_rad_s": max(rms) if rms else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arduplane_option(p)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--wind", type=float, default=0.3 * 22.0, help="m/s (default 30 %% of the 22 m/s airspeed)")
    p.add_argument("--turbulence", type=float, default=2.0, help="SIM_WIND_TURB, m/s (default 2)")
    p.add_argument("--duration", type=float, default=600.0,
                   help="simulated seconds of each run of the calm design (the wind design flies its 1300 s)")
    args = p.parse_args(argv)
    binary = arduplane_path(p, args)
    out = args.out or Path(tempfile.mkdtemp(prefix="wind-"))
    rows = []
    for autopilot in ("arduplane", "ours"):
        runs = [(CALM_DESIGN, 0.0, 0.0, args.duration), (CALM_DESIGN, args.wind, 0.0, args.duration),
                (CALM_DESIGN, args.wind, args.turbulence, args.duration), (WIND_DESIGN, 6.6, args.turbulence, None)]
        for scenario, wind, turbulence, duration in runs:
            print(f"{autopilot}, {scenario.stem}, wind {wind:g} m/s, turbulence {turbulence:g} m/s ...", flush=True)
            rows.append(fly(scenario, autopilot, wind, turbulence, duration,
                            out / f"{autopilot}-{scenario.stem}-{wind:g}-{turbulence:g}", binary))
    print("| design | autopilot | wind (m/s) | turbulence (m/s) | min separation (m) | min aux distance (m) | largest aircraft–aux (m) | r_B (m) "
          "| peak tracking error (m) | turn-rate tracking rms (rad/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['design']} | {r['autopilot']} | {r['wind_m_s']:g} | {r['turbulence_m_s']:g} | {r['min_vehicle_distance_m']:.0f} | {r['min_aux_distance_m']:.0f} "
              f"| {r['max_aux_offset_m']:.0f} | {r['r_b_m']:.0f} | {r['peak_tracking_error_m']:.0f} "
              f"| {r['turn_rate_tracking_rms_rad_s']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
