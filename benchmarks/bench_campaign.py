"""Campaign throughput of every shipped spec on the compiled kernel against the NumPy engine.

    OMP_NUM_THREADS=1 taskset -c 0 .venv/bin/python -m benchmarks.bench_campaign [--encounters N] [--specs a,b]

For each spec in config/campaign/, the same encounters (seed 0, indices 0..N-1) are flown whole
in one set of arrays, as a campaign's chunk flies, on one core: first on the NumPy engine (the
reference), then on the kernel, whose compilation is loaded from its cache beforehand. Printed:
encounters per second on each, and the ratio. A campaign's worker processes each fly such
chunks (of ``chunk_encounters``, 250 in the shipped specs), so on W cores a campaign's rate is
about W times these. The kernel flies every degradation but intruders; ``intruders.toml`` flies
on the NumPy engine either way and is timed once.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from sim_bridge.batch import kernel
from sim_bridge.batch.engine import Swarms
from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.runner import fly_encounters
from sim_bridge.campaign.spec import load_spec

SPECS = Path(__file__).resolve().parent.parent / "config" / "campaign"


def encounters_per_s(spec, encounters, compiled: bool) -> float:
    started = time.perf_counter()
    fly_encounters(spec, encounters, compiled)
    return len(encounters) / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--encounters", type=int, default=50, help="per spec (default 50)")
    parser.add_argument("--specs", default="", help="comma-separated names (default: every shipped spec)")
    args = parser.parse_args()
    names = args.specs.split(",") if args.specs else sorted(p.stem for p in SPECS.glob("*.toml"))
    print(f"{'spec':22s} {'aircraft':>8s} {'NumPy enc/s':>12s} {'kernel enc/s':>13s} {'ratio':>7s}")
    for name in names:
        spec = load_spec(SPECS / f"{name}.toml")
        encounters = [draw_encounter(spec, 0, i) for i in range(args.encounters)]
        aircraft = sum(len(e.scenario.vehicles) for e in encounters)
        reference = encounters_per_s(spec, encounters, compiled=False)
        probe = Swarms([encounters[0].scenario], [spec.radio], spec.step_s, spec.batch, spec.margins)
        if not kernel.covers(probe):
            print(f"{name:22s} {aircraft:8d} {reference:12.2f} {'(NumPy)':>13s} {'1.00':>7s}")
            continue
        probe.fly(2)  # the kernel's compilation, loaded (or compiled) before it is timed
        ours = encounters_per_s(spec, encounters, compiled=True)
        print(f"{name:22s} {aircraft:8d} {reference:12.2f} {ours:13.2f} {ours / reference:6.2f}x")


if __name__ == "__main__":
    main()
