"""``swarm-sim campaign``: draw, fly and judge a campaign's encounters on a pool of local worker
processes or a Dask cluster, then write what it found (docs/campaign.md):

    DIR/campaign.json      the figures (schema in docs/campaign.md)
    DIR/encounters.csv     one row per encounter
    DIR/encounters/*.toml  every failing encounter and the closest few, for ``swarm-sim batch``
    DIR/report.md, DIR/campaign.png, DIR/index.html (the report, for a browser)

Progress goes to standard error: a bar on a terminal, a line every few seconds in a log
(``sim_bridge/output/progress.py``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, TextIO

import tomli_w

from sim_bridge.campaign.generator import draw_encounter
from sim_bridge.campaign.report import plot_campaign, report_blocks, write_report
from sim_bridge.campaign.results import SCHEMA_VERSION, summarise, to_replay, write_table
from sim_bridge.campaign.runner import Outcome, fly_chunk
from sim_bridge.campaign.spec import CampaignSpec
from sim_bridge.output.progress import Progress
from sim_bridge.output.run_index import write_campaign_index


BACKENDS = ("local", "dask")


@dataclass(frozen=True)
class CampaignOptions:
    out_dir: Path
    encounters: int = 1000
    seed: int = 0
    workers: int = 0  # 0: one per core (local processes, or a local Dask cluster's)
    progress: TextIO | None = sys.stderr
    backend: str = "local"  # one of BACKENDS
    scheduler: str | None = None  # dask: a running scheduler's address; None: a local cluster on loopback


def chunks(total: int, size: int) -> list[range]:
    return [range(start, min(start + size, total)) for start in range(0, total, size)]


def _fly(spec: CampaignSpec, seed: int, ranges: list[range], workers: int) -> Iterator[tuple[range, list[Outcome]]]:
    """Chunks on local worker processes, each chunk flown whole by one of them."""
    if workers == 1:
        for r in ranges:
            yield r, fly_chunk(spec, seed, r)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(fly_chunk, spec, seed, r): r for r in ranges}
        for future in as_completed(futures):
            yield futures[future], future.result()


def _fly_dask(spec: CampaignSpec, seed: int, ranges: list[range], workers: int,
              scheduler: str | None) -> Iterator[tuple[range, list[Outcome]]]:
    """Chunks as tasks of a Dask cluster: the one at ``scheduler`` (its workers need this
    package, the same version), or a local one of ``workers`` processes on loopback."""
    from distributed import Client, LocalCluster, as_completed as dask_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
    try:
        with Client(scheduler or cluster) as client:
            futures = {client.submit(fly_chunk, spec, seed, r, pure=False): r for r in ranges}
            for future in dask_completed(futures):
                yield futures[future], future.result()
    finally:
        if cluster is not None:
            cluster.close()


def run_campaign(spec: CampaignSpec, source: str, options: CampaignOptions) -> dict:
    """Fly ``options.encounters`` encounters of ``spec`` and write the campaign's files."""
    if options.backend not in BACKENDS:
        raise ValueError(f"backend: one of {BACKENDS}, got {options.backend!r}")
    workers = options.workers or os.cpu_count() or 1
    ranges = chunks(options.encounters, spec.campaign.chunk_encounters)
    started = time.perf_counter()
    by_index: dict[int, Outcome] = {}
    if options.backend == "dask":
        flights = _fly_dask(spec, options.seed, ranges, workers, options.scheduler)
    else:
        flights = _fly(spec, options.seed, ranges, min(workers, len(ranges)))
    bar = None
    if options.progress is not None:
        bar = Progress(options.encounters, f"campaign {spec.campaign.name}", "encounters", stream=options.progress)
    try:
        for _, outcomes in flights:
            by_index.update((o.index, o) for o in outcomes)
            if bar is not None:
                bar.update_to(len(by_index))
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - started
    outcomes = [by_index[i] for i in range(options.encounters)]

    out = Path(options.out_dir)
    (out / "encounters").mkdir(parents=True, exist_ok=True)
    replays = []
    for o, why in to_replay(outcomes):
        e = draw_encounter(spec, options.seed, o.index)
        path = out / "encounters" / f"{e.raw['scenario']['name']}.toml"
        path.write_text(f"# {why}: replay with swarm-sim batch {path.name} --out DIR\n" + tomli_w.dumps(e.raw))
        replays.append({"index": o.index, "why": why, "file": str(path.relative_to(out)),
                        "min_separation_m": o.min_separation_m})
    summary = {
        "schema": SCHEMA_VERSION,
        "spec": {"file": source, "name": spec.campaign.name, "tables": spec.raw},
        "seed": options.seed,
        "workers": workers,
        "backend": options.backend,
        "duration_s": spec.campaign.duration_s,
        "step_s": spec.step_s,
        "deadlock_open_s": spec.deadlock_open_s,
        **summarise(outcomes, spec.campaign.duration_s, spec.geometry.safe_distance_m, spec.campaign.settle_fraction,
                    spec.traffic.safe_distance_for(spec.geometry)),
        "wall_s": wall,
        "encounters_per_s": options.encounters / wall if wall > 0 else None,
        "replays": replays,
    }
    (out / "campaign.json").write_text(json.dumps(summary, indent=2) + "\n")
    write_table(outcomes, out / "encounters.csv")
    plot_campaign(outcomes, spec, out / "campaign.png")
    write_report(summary, out / "report.md")
    write_campaign_index(out, report_blocks(summary))
    return summary
