"""Eq. 15 against the standoff heading law (docs/controller.md §12), side by side on the same
encounters (seed 0) in every row:

* ``designed``: the vehicle of docs/controller.md §10 (``swarm-sim design --aircraft
  bot:speed=2,bank=15 --safe-distance 10``), in dense crossings (6-8 aircraft, crossing and
  converging) of 2,500 s, with an instant turn or a 0.3 s lag and 0.3 s dead time, an ideal radio
  or 100-500 ms of latency and up to 50 % loss. ``eq18`` rows fly the vehicle eq. 18 designs
  (r_phi = r_B = 43 m, at R = 400 m) under both laws, without margins: the largest offset is
  judged against r_B. ``standoff`` rows fly the vehicle designed for the standoff law and the
  margins of a 20 Hz loop, a 0.6 s turn response and 0.65 s old peer states (r_phi = r_B = 26 m,
  R = 141 m), with the margins applied: judged against r_B' = r_phi + control_period + turn_response;
* ``specs``: the shipped campaign specs under both laws: separation, resolution, back on track and
  the largest offset / r_B (Table I's types have r_B < r_phi, which bounds them under the standoff law);
* ``long``: the standoff-designed vehicle with the margins applied, in the dense crossings with its
  0.6 s turn response as a lag (the compiled kernel's model), for ``--long-encounters`` encounters.

    python -m benchmarks.campaign_heading_laws [--part designed,specs,long] [--encounters N]
        [--long-encounters N] [--workers W] [--out DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import tomllib
from dataclasses import asdict
from pathlib import Path

from sim_bridge.campaign.campaign import CampaignOptions, run_campaign
from sim_bridge.campaign.spec import load_spec, spec_from_dict
from swarm_agent.config.scenario import apply_overrides
from swarm_agent.core.design import AircraftLimits, design_swarm
from swarm_agent.core.margins import Conditions

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "config" / "campaign" / "paper_types.toml"
LAWS = ("eq15", "standoff")
TURNS = ((0.0, 0.0), (0.3, 0.3))  # lag, dead time (s)
RADIOS = ((0.0, 0.0), (0.1, 0.0), (0.5, 0.5))  # latency (s), loss
SPECS = {"paper_types": 1000, "paper_types_margins": 1000, "dense": 200, "fixedwing": 100}
AGENT = Conditions(0.05, 0.6, 0.0, 0.65)  # 20 Hz, ArduPlane-like turn response, peer age


def dense_crossings(vehicle: str, heading_law: str, overrides: list[str]):
    """The dense crossings of ``vehicle`` (``eq18`` or ``standoff``) flown under ``heading_law``."""
    bot = [AircraftLimits("bot", 2.0, 15.0)]
    if vehicle == "eq18":
        design = design_swarm(bot, safe_distance_m=10.0, comm_range_m=400.0)
    else:
        design = design_swarm(bot, safe_distance_m=10.0, margin_conditions=AGENT, heading_law="standoff")
    raw = tomllib.loads(BASE.read_text())
    raw["swarm"] = asdict(design.geometry)
    raw["vehicle_types"] = {"bot": asdict(design.vehicle_types["bot"])}
    raw["campaign"].update(duration_s=2500.0, heading_law=heading_law)
    raw["encounters"].update(types=["bot"], aircraft_min=6, aircraft_max=8, geometries=["crossing", "converging"])
    if vehicle == "standoff":
        raw["margins"] = {"apply": True}
    apply_overrides(raw, overrides)
    return spec_from_dict(raw)


def _run(spec, source: str, out: Path, encounters: int, workers: int) -> dict:
    return run_campaign(spec, source, CampaignOptions(out, encounters=encounters, workers=workers, progress=None))


def _offsets(s: dict) -> str:
    return f"{s['excursions']['aircraft']} | {s['excursions']['largest_ratio']:.3f}"


def designed(args) -> None:
    print("| vehicle | heading law | turn lag + dead time (s) | latency (ms) | loss | judged against | separation lost "
          "| auxiliaries below r + 2 max r_B | aircraft beyond it | largest offset / it |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for vehicle, laws in (("eq18", LAWS), ("standoff", ("standoff",))):
        for lag, delay in TURNS:
            for latency, loss in RADIOS:
                for law in laws:
                    overrides = [f"radio.latency_s={latency}", f"radio.loss_probability={loss}",
                                 f"batch.turn_lag_s={lag}", f"batch.turn_delay_s={delay}"]
                    spec = dense_crossings(vehicle, law, overrides)
                    name = f"{vehicle}-{law}-lag{lag:g}-lat{latency:g}-loss{loss:g}"
                    s = _run(spec, str(BASE), args.out / name, args.encounters, args.workers)
                    print(f"| {vehicle} | {law} | {lag + delay:g} | {1e3 * latency:.0f} | {loss:g} "
                          f"| {'r_B' + chr(39) if vehicle == 'standoff' else 'r_B'} "
                          f"| {s['separation_losses']['encounters']} | {s['aux_violations']['encounters']} "
                          f"| {_offsets(s)} |", flush=True)


def specs(args) -> None:
    print("| spec | heading law | encounters | separation lost | min separation / r | judged | resolved "
          "| back on track | back on track p95 | aircraft beyond r_B | largest offset / r_B |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, encounters in SPECS.items():
        path = ROOT / "config" / "campaign" / f"{name}.toml"
        for law in LAWS:
            spec = load_spec(path, [f"campaign.heading_law={law}"])
            s = _run(spec, str(path), args.out / f"{name}-{law}", encounters * args.scale, args.workers)
            live = s["liveness"]
            p95 = live["back_on_track"]["all_s"]["p95"]
            print(f"| {name} | {law} | {s['encounters']} | {s['separation_losses']['encounters']} "
                  f"| {s['min_separation_m']['over_r']['min']:.2f} | {live['encounters']} "
                  f"| {100 * live['resolved_share']:.2f} % | {100 * live['back_on_track']['rate']:.1f} % "
                  f"| {'—' if p95 is None else f'{p95:.0f} s'} | {_offsets(s)} |", flush=True)


def long(args) -> None:
    spec = dense_crossings("standoff", "standoff", ["batch.turn_lag_s=0.6", "batch.turn_delay_s=0.0"])
    s = _run(spec, str(BASE), args.out / "long", args.long_encounters, args.workers)
    print(f"standoff-designed vehicle, margins applied, 0.6 s turn lag, ideal radio: {s['encounters']} encounters, "
          f"{s['aircraft']} aircraft, {s['aircraft_hours']:.0f} aircraft-hours; separation lost in "
          f"{s['separation_losses']['encounters']}, auxiliaries below r + 2 max r_B' in {s['aux_violations']['encounters']}, "
          f"aircraft beyond r_B' {s['excursions']['aircraft']}, largest offset {s['excursions']['largest_ratio']:.4f} r_B'",
          flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", default="designed,specs,long")
    p.add_argument("--encounters", type=int, default=100, help="encounters of each designed-vehicle row")
    p.add_argument("--scale", type=int, default=1, help="multiply the encounters of each spec row")
    p.add_argument("--long-encounters", type=int, default=10_000)
    p.add_argument("--workers", type=int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    args.out = args.out or Path(tempfile.mkdtemp(prefix="heading-laws-"))
    parts = {"designed": designed, "specs": specs, "long": long}
    for part in args.part.split(","):
        parts[part](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
