"""Liveness of the tracking laws on the shipped campaign specs: eq. 23 with the spec's γ and with
γ at its bound (v^d + κ^o), and the budget law (docs/controller.md §11) with both, on the same
encounters (seed 0) in every row.

    python -m benchmarks.campaign_liveness [--encounters N [N ...]] [--out DIR]

Liveness is judged, as in campaign.json, on the encounters whose desired tracks are pairwise at
least h^α apart over the last quarter of their duration.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from sim_bridge.campaign.campaign import CampaignOptions, run_campaign
from sim_bridge.campaign.spec import load_spec

ROOT = Path(__file__).resolve().parent.parent
SPECS = ("paper_types", "dense", "fixedwing")
DEFAULT_ENCOUNTERS = (10_000, 1_000, 500)
RULES = (("eq23", False), ("eq23", True), ("budget", True), ("budget", False))  # law, gamma at its bound


def _gamma_at_bound(path: Path) -> list[str]:
    spec = load_spec(path)
    return [f"vehicle_types.{name}.gamma_m_s={t.desired_speed_m_s + t.kappa_o_m_s!r}"
            for name, t in spec.vehicle_types.items()]


def _at(x: float | None) -> str:
    return "—" if x is None else f"{x:.0f} s"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--encounters", type=int, nargs=len(SPECS), default=DEFAULT_ENCOUNTERS,
                   help=f"encounters of each spec, in the order {', '.join(SPECS)}")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="liveness-"))
    print("| spec | law | γ | encounters | separation lost | aircraft beyond r_B (largest / r_B) | deadlocked "
          "| judged | resolved | back on track | back on track p50 / p95 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, encounters in zip(SPECS, args.encounters):
        path = ROOT / "config" / "campaign" / f"{name}.toml"
        for law, at_bound in RULES:
            spec = load_spec(path, [f"campaign.law={law}", *(_gamma_at_bound(path) if at_bound else [])])
            run = out / f"{name}-{law}-{'bound' if at_bound else 'spec'}"
            s = run_campaign(spec, str(path), CampaignOptions(run, encounters=encounters, progress=None))
            live = s["liveness"]
            back = live["back_on_track"]
            print(f"| {name} | {law} | {'bound' if at_bound else 'spec'} | {s['encounters']} "
                  f"| {s['separation_losses']['encounters']} "
                  f"| {s['excursions']['aircraft']} ({s['excursions']['largest_ratio']:.3f}) "
                  f"| {s['deadlocks']['encounters']} | {live['encounters']} "
                  f"| {100 * live['resolved_share']:.2f} % | {100 * back['rate']:.1f} % "
                  f"| {_at(back['all_s']['p50'])} / {_at(back['all_s']['p95'])} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
