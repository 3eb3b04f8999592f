"""``swarm-sim campaign``, end to end in real worker processes: the same seed gives the same
results whatever the number of workers and the backend (a local pool, a Dask cluster on
loopback), campaign.json has its schema, a saved encounter replays."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from tests.conftest import CONFIG, ROOT

pytestmark = pytest.mark.slow

SPEC = CONFIG / "campaign" / "paper_types.toml"
ENCOUNTERS = 300


def _campaign(out, workers: int, *backend: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "campaign", str(SPEC), "--out", str(out),
                           "--encounters", str(ENCOUNTERS), "--seed", "42", "--workers", str(workers), *backend],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "300/300 encounters" in proc.stderr
    return json.loads((out / "campaign.json").read_text())


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    one = tmp_path_factory.mktemp("one-worker")
    two = tmp_path_factory.mktemp("two-workers")
    return (one, _campaign(one, 1)), (two, _campaign(two, 2))


def test_the_same_seed_gives_the_same_results_with_one_worker_or_two(runs):
    (one, a), (two, b) = runs
    assert (one / "encounters.csv").read_text() == (two / "encounters.csv").read_text()
    same = ("separation_losses", "deadlocks", "back_on_track", "time_to_resolve_s", "excursions", "by_geometry")
    assert {k: a[k] for k in same} == {k: b[k] for k in same}


def test_a_dask_cluster_gives_the_same_results_as_the_local_pool(runs, tmp_path):
    (one, _), _ = runs
    s = _campaign(tmp_path, 2, "--backend", "dask")
    assert s["backend"] == "dask"
    assert (tmp_path / "encounters.csv").read_text() == (one / "encounters.csv").read_text()


def test_campaign_json_has_its_schema(runs):
    (_, s), _ = runs
    assert s["schema"] == 1 and s["encounters"] == ENCOUNTERS and s["seed"] == 42
    for key in ("separation_losses", "aux_violations", "deadlocks"):
        assert set(s[key]) >= {"encounters", "rate", "upper_95"}
    assert set(s["excursions"]) == {"encounters", "aircraft", "largest_ratio"}
    assert s["separation_losses"]["encounters"] == 0 and 0 < s["separation_losses"]["upper_95"] < 0.011
    assert s["aircraft_hours"] > 0 and s["replays"]


def test_a_saved_encounter_replays_in_the_batch_simulator_to_the_same_closest_approach(runs, tmp_path):
    (out, s), _ = runs
    replay = s["replays"][0]
    proc = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "batch", str(out / replay["file"]), "--out",
                           str(tmp_path), "--no-progress", "--no-plots"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["min_vehicle_distance_m"] == pytest.approx(replay["min_separation_m"], abs=5e-4)  # mm in metrics.json
    with (out / "encounters.csv").open() as fh:
        row = next(r for r in csv.DictReader(fh) if int(r["index"]) == replay["index"])
    assert float(row["min_separation_m"]) == pytest.approx(replay["min_separation_m"], rel=1e-5)


def test_the_report_and_figure_are_written(runs):
    (out, _), _ = runs
    assert (out / "campaign.png").stat().st_size > 10_000
    assert "separation lost" in (out / "report.md").read_text()


def test_the_index_page_shows_the_report_its_figure_and_links_its_files(runs):
    (out, _), _ = runs
    page = (out / "index.html").read_text()
    assert "<th>separation lost</th>" in page and '<img src="campaign.png"' in page
    for name in ("campaign.json", "encounters.csv", "report.md", "encounters/"):
        assert f'href="{name}"' in page
