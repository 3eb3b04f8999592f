"""Campaigns with and without the margins by design (docs/controller.md §10), across peer
latency up to 500 ms and loss up to 50 %: Table I's types (``config/campaign/paper_types.toml``)
at the agent's 20 Hz, the same encounters (seed 0) in every row.

    python -m benchmarks.campaign_margins [--encounters N] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from sim_bridge.campaign.campaign import CampaignOptions, run_campaign
from sim_bridge.campaign.spec import load_spec
from swarm_agent.config.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "config" / "campaign" / "paper_types.toml"
RADIOS = ((0.0, 0.0), (0.1, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5))  # latency s, loss
TURNS = ((0.0, 0.0), (0.05, 0.05))  # lag, dead time: the paper's, a small vehicle's


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--encounters", type=int, default=1000)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="margins-"))
    print("| latency (ms) | loss | turn lag + dead time (s) | margins | r^α used (m) | separation lost | "
          "auxiliaries below r + 2 max r_B' | aircraft beyond r_B' | largest offset / r_B' | deadlocked |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for lag, delay in TURNS:
        for latency, loss in RADIOS:
            for apply in (False, True):
                overrides = [f"radio.latency_s={latency}", f"radio.loss_probability={loss}", f"batch.turn_lag_s={lag}",
                             f"batch.turn_delay_s={delay}", f"margins.apply={'true' if apply else 'false'}"]
                spec = load_spec(SPEC, overrides)
                name = f"lat{latency:g}-loss{loss:g}-lag{lag:g}-{'on' if apply else 'off'}"
                row = f"| {1e3 * latency:.0f} | {loss:g} | {lag + delay:g} | {'on' if apply else 'off'}"
                try:
                    r_alpha = _r_alpha_used(spec)
                except ConfigError as exc:
                    print(f"{row} | refused: {exc.violations[0].rule} | | | | | |", flush=True)
                    continue
                s = run_campaign(spec, str(SPEC), CampaignOptions(out / name, encounters=args.encounters, progress=None))
                print(f"{row} | {r_alpha:.2f} "
                      f"| {s['separation_losses']['encounters']} | {s['aux_violations']['encounters']} "
                      f"| {s['excursions']['aircraft']} | {s['excursions']['largest_ratio']:.3f} "
                      f"| {100 * s['deadlocks']['rate']:.1f} % |", flush=True)
    return 0


def _r_alpha_used(spec) -> float:
    from sim_bridge.campaign.generator import draw_encounter
    from sim_bridge.swarms import Swarms
    e = draw_encounter(spec, 0, 0)
    return Swarms([e.scenario], [spec.radio], spec.step_s, spec.batch, spec.margins).geometry.r_alpha_m


if __name__ == "__main__":
    raise SystemExit(main())
