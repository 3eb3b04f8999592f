"""An agent killed and an agent frozen mid-encounter, on the real ArduPlane firmware and on our
SITL: how far the stopped aircraft got from the loiter point its peers last heard, against the
ghost radius it published, and the separation kept. Prints a table and writes
``docs/figures/agent_stops.png``.

    python -m benchmarks.agent_stops [--arduplane PATH] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks.firmware_option import add_arduplane_option, arduplane_path
from sim_bridge.swarm.agent_stops import STOPS, fly_with_an_agent_stopped, plot_agent_stop

ROOT = Path(__file__).resolve().parents[1]
RUNS = {"ours": (ROOT / "config" / "sitl_headon.toml", 330.0),
        "arduplane": (ROOT / "config" / "arduplane_headon2.toml", 280.0)}
SPEEDUP = 10.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arduplane_option(p)
    p.add_argument("--out", type=Path, default=None, help="where the runs go (default: a temporary directory)")
    p.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "agent_stops.png")
    args = p.parse_args(argv)
    binary = arduplane_path(p, args)
    out = args.out or Path(tempfile.mkdtemp(prefix="agent-stops-"))

    runs = []
    for autopilot, (config, duration_s) in RUNS.items():
        for stop in STOPS:
            print(f"{autopilot}: agent 2 {STOPS[stop]} ...", flush=True)
            runs.append(fly_with_an_agent_stopped(config, out / f"{autopilot}-{stop}", autopilot=autopilot, stop=stop,
                                                  speedup=SPEEDUP, duration_s=duration_s,
                                                  arduplane=binary if autopilot == "arduplane" else None))

    header = ("autopilot", "stop", "stopped at (s)", "ghost radius d (m)", "largest distance from the loiter point (m)",
              "min separation (m)", "violations")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in runs:
        row = r.row()
        print(f"| {row['autopilot']} | {STOPS[row['stop']]} | {row['stopped_s']:.0f} | {row['ghost_radius_m']:.0f} | "
              f"{row['stray_m']:.0f} | {row['min_vehicle_distance_m']:.0f} | {row['separation_violations']} |")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 11.5))
    for ax, r in zip(axes.ravel(), runs):
        plot_agent_stop(ax, r)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=120)
    print(f"figure: {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
