"""Campaigns with and without the margins by design (docs/controller.md §10), across peer
latency up to 500 ms and loss up to 50 %, the same encounters (seed 0) in every row of a vehicle
but where the margins move the starts (campaign encounters start the auxiliaries outside the
r^alpha flown):

* Table I's types (``config/campaign/paper_types.toml``) at the agent's 20 Hz: their auxiliaries
  are as fast as their aircraft (v_a = v), so with the margins applied they are refused
  (``margin_heading``): no bound exists for a loop that acts late;
* a vehicle from ``swarm-sim design --aircraft bot:speed=2,bank=15 --safe-distance 10
  --control-rate 20 --turn-response 0.6 --peer-age 0.65``, in dense crossings (6-8 aircraft,
  crossing and converging) of 2,500 s, with its 0.6 s turn response or the paper's instant one;
* ``eq18``: the same aircraft designed by eq. 18 alone (``--range 400``, without ``--control-rate``:
  r_phi = r_B = 43 m, the range long enough for the margins' band), in the same crossings.

    python -m benchmarks.campaign_margins [--encounters N] [--vehicles table_i,designed,eq18] [--workers W] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import tomllib
from dataclasses import asdict
from pathlib import Path

from sim_bridge.campaign.campaign import CampaignOptions, run_campaign
from sim_bridge.campaign.spec import load_spec, spec_from_dict
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import apply_overrides

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "config" / "campaign" / "paper_types.toml"
RADIOS = ((0.0, 0.0), (0.1, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5))  # latency s, loss
TURNS = {"table_i": ((0.0, 0.0), (0.05, 0.05)),  # lag, dead time: the paper's, a small vehicle's
         "designed": ((0.0, 0.0), (0.3, 0.3)),  # the paper's, the one designed for
         "eq18": ((0.0, 0.0), (0.3, 0.3))}


def designed_spec(overrides: list[str], for_margins: bool = True):
    """The designed vehicle's campaign: paper_types.toml's tables with its vehicle and radii;
    designed for the margins of a 20 Hz loop, a 0.6 s turn response and 0.65 s old peer states,
    or by eq. 18 alone at R = 400 m."""
    from swarm_agent.core.design import AircraftLimits, design_swarm
    from swarm_agent.core.margins import Conditions
    if for_margins:
        design = design_swarm([AircraftLimits("bot", 2.0, 15.0)], safe_distance_m=10.0,
                              margin_conditions=Conditions(0.05, 0.6, 0.0, 0.65))
    else:
        design = design_swarm([AircraftLimits("bot", 2.0, 15.0)], safe_distance_m=10.0, comm_range_m=400.0)
    raw = tomllib.loads(SPEC.read_text())
    raw["swarm"] = asdict(design.geometry)
    raw["vehicle_types"] = {"bot": asdict(design.vehicle_types["bot"])}
    raw["campaign"]["duration_s"] = 2500.0
    raw["encounters"].update(types=["bot"], aircraft_min=6, aircraft_max=8, geometries=["crossing", "converging"])
    apply_overrides(raw, overrides)
    return spec_from_dict(raw)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--encounters", type=int, default=1000)
    p.add_argument("--vehicles", default="table_i,designed,eq18")
    p.add_argument("--workers", type=int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="margins-"))
    print("| vehicle | latency (ms) | loss | turn lag + dead time (s) | margins | r^α used (m) | separation lost | "
          "auxiliaries below r + 2 max r_B' | aircraft beyond r_B' | largest offset / r_B' | deadlocked |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for vehicle in args.vehicles.split(","):
        for lag, delay in TURNS[vehicle]:
            for latency, loss in RADIOS:
                for apply in (False, True):
                    overrides = [f"radio.latency_s={latency}", f"radio.loss_probability={loss}", f"batch.turn_lag_s={lag}",
                                 f"batch.turn_delay_s={delay}", f"margins.apply={'true' if apply else 'false'}"]
                    spec = load_spec(SPEC, overrides) if vehicle == "table_i" else designed_spec(overrides, vehicle == "designed")
                    name = f"{vehicle}-lat{latency:g}-loss{loss:g}-lag{lag:g}-{'on' if apply else 'off'}"
                    row = f"| {vehicle} | {1e3 * latency:.0f} | {loss:g} | {lag + delay:g} | {'on' if apply else 'off'}"
                    try:
                        r_alpha = _r_alpha_used(spec)
                    except ConfigError as exc:
                        print(f"{row} | refused: {', '.join(v.rule for v in exc.violations)} | | | | | |", flush=True)
                        continue
                    s = run_campaign(spec, str(SPEC), CampaignOptions(out / name, encounters=args.encounters,
                                                                      workers=args.workers, progress=None))
                    print(f"{row} | {r_alpha:.2f} "
                          f"| {s['separation_losses']['encounters']} | {s['aux_violations']['encounters']} "
                          f"| {s['excursions']['aircraft']} | {s['excursions']['largest_ratio']:.3f} "
                          f"| {100 * s['deadlocks']['rate']:.1f} % |", flush=True)
    return 0


def _r_alpha_used(spec) -> float:
    from sim_bridge.batch.engine import Swarms
    from sim_bridge.campaign.generator import draw_encounter
    e = draw_encounter(spec, 0, 0)
    return Swarms([e.scenario], [spec.radio], spec.step_s, spec.batch, spec.margins).geometry.r_alpha_m


if __name__ == "__main__":
    raise SystemExit(main())
