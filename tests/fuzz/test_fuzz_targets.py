"""The fuzz targets in the suite: their corpora replayed, and a short coverage-guided run each."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from tests.fuzz.run import CORPUS, ROOT, TARGETS, seed_name

SHORT_RUN = 2000  # inputs per target: a smoke run; campaigns run millions (docs/fuzzing.md)


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_every_corpus_input_keeps_the_contract(target):
    check = importlib.import_module(f"tests.fuzz.{target}").check
    inputs = sorted((CORPUS / target).iterdir())
    assert inputs, f"no corpus for {target}"
    for path in inputs:
        check(path.read_bytes())


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_the_targets_seeds_are_in_its_corpus(target):
    seeds = importlib.import_module(f"tests.fuzz.{target}").seeds()
    assert seeds and all((CORPUS / target / seed_name(data)).is_file() for data in seeds)


@pytest.mark.slow
@pytest.mark.parametrize("target", sorted(TARGETS))
def test_a_short_fuzzing_run_breaks_no_contract(target, tmp_path):
    pytest.importorskip("atheris")
    run = subprocess.run([sys.executable, "-m", "tests.fuzz.run", target, "--runs", str(SHORT_RUN), "--quiet",
                          "--artifacts", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.rstrip().endswith(": ok"), run.stdout
