"""index.html of a run directory: opens from the file system and shows the metrics and figures."""

from html.parser import HTMLParser

import pytest

from sim_bridge.batch.simulate import simulate
from sim_bridge.output.run_files import write_run_output
from sim_bridge.output.run_index import write_run_index
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG


class Page(HTMLParser):
    def __init__(self, text: str):
        super().__init__()
        self.tags: list[str] = []
        self.references: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.references += [value for name, value in attrs if name in ("src", "href")]


@pytest.fixture(scope="module")
def record():
    return simulate(load_scenario(CONFIG / "paper8.toml"), duration_s=30.0).record


@pytest.fixture(scope="module")
def run_dir(record, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    write_run_output(record, out)
    return out


def test_every_run_directory_gets_an_index_page(run_dir):
    assert (run_dir / "index.html").is_file()


def test_the_index_shows_every_figure_of_the_run(run_dir):
    page = Page((run_dir / "index.html").read_text())
    images = [ref for ref in page.references if ref.endswith(".png")]
    assert images == ["trajectories.png", "separation.png", "tracking_error.png"]


def test_the_index_links_only_files_that_exist_beside_it(run_dir):
    page = Page((run_dir / "index.html").read_text())
    assert page.references
    for ref in page.references:
        assert "://" not in ref and not ref.startswith("/")
        assert (run_dir / ref).exists(), ref


def test_the_index_needs_no_script_and_no_network(run_dir):
    page = Page((run_dir / "index.html").read_text())
    assert "script" not in page.tags and "link" not in page.tags


def test_the_index_tabulates_the_separation_and_every_aircraft(run_dir, record):
    text = (run_dir / "index.html").read_text()
    assert "Separation kept" in text and "closest approach of two aircraft" in text
    assert text.count("<tr>") >= record.n_vehicles


def test_a_run_written_without_figures_says_so(record, tmp_path):
    write_run_output(record, tmp_path, plots=False)
    text = (tmp_path / "index.html").read_text()
    assert "<img" not in text and "--no-plots" in text


def test_a_lost_separation_is_the_first_thing_the_index_says(tmp_path):
    metrics = {"scenario": "s", "mode": "batch", "params": {"r_m": 4.0}, "min_vehicle_distance_m": 2.5,
               "separation_violations": 3, "vehicles": [], "conflicts": [{"start_s": 1.0, "end_s": 2.0}]}
    text = write_run_index(tmp_path, metrics).read_text()
    assert text.index("Separation violated: 3 samples") < text.index("<h2>Summary</h2>")


def test_text_from_the_run_is_escaped(tmp_path):
    metrics = {"scenario": "<b>x</b>", "mode": "batch", "params": {}, "vehicles": [], "conflicts": []}
    text = write_run_index(tmp_path, metrics).read_text()
    assert "<b>x</b>" not in text and "&lt;b&gt;x&lt;/b&gt;" in text
