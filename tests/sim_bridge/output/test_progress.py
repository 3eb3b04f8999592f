"""Progress: a bar on a terminal, plain periodic lines in a log."""

import io
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.output.progress import Progress

ROOT = Path(__file__).resolve().parents[3]


class Clock:
    def __init__(self):
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _log_progress(total=400.0, period_s=10.0):
    clock, log = Clock(), io.StringIO()
    return Progress(total, "paper8 swarm", "sim s", stream=log, period_s=period_s, clock=clock), clock, log


def test_a_log_gets_no_line_before_the_period_has_passed():
    progress, clock, log = _log_progress()
    clock.now_s = 9.0
    progress.update_to(100.0)
    assert log.getvalue() == ""


def test_a_log_gets_one_line_per_period_with_the_work_done_and_the_time_left():
    progress, clock, log = _log_progress()
    clock.now_s = 10.0
    progress.update_to(100.0)
    clock.now_s = 15.0
    progress.update_to(150.0)
    assert log.getvalue() == "paper8 swarm: 100/400 sim s (25 %), 10 s elapsed, about 30 s left\n"


def test_a_finished_job_ends_its_log_with_the_time_it_took():
    progress, clock, log = _log_progress()
    clock.now_s = 42.0
    progress.update_to(400.0)
    progress.close()
    assert log.getvalue().splitlines()[-1] == "paper8 swarm: 400/400 sim s (100 %), done in 42 s"


def test_a_job_stopped_early_says_so():
    progress, clock, log = _log_progress()
    clock.now_s = 5.0
    progress.update_to(120.0)
    progress.close()
    progress.close()
    assert log.getvalue() == "paper8 swarm: 120/400 sim s (30 %), stopped after 5 s\n"


def test_a_pause_is_said_at_once_and_the_time_left_counts_only_the_work_after_it():
    progress, clock, log = _log_progress()
    progress.pause("compiling the kernel")
    clock.now_s = 20.0
    progress.resume()
    clock.now_s = 30.0
    progress.update_to(100.0)  # 100 in the 10 s since the pause ended: 300 more take 30 s
    assert log.getvalue().splitlines() == ["paper8 swarm: 0/400 sim s (0 %), compiling the kernel",
                                           "paper8 swarm: 100/400 sim s (25 %), 30 s elapsed, about 30 s left"]


def test_no_time_left_is_guessed_before_work_is_done_after_a_pause():
    progress, clock, log = _log_progress()
    clock.now_s = 5.0
    progress.update_to(50.0)
    progress.pause("compiling the kernel")
    clock.now_s = 20.0
    progress.resume()
    progress.update_to(50.0)
    assert log.getvalue().splitlines()[-1] == "paper8 swarm: 50/400 sim s (12 %), 20 s elapsed"


def test_a_terminal_shows_a_pause_beside_its_bar():
    clock, terminal = Clock(), Terminal()
    progress = Progress(400.0, "paper8 swarm", "sim s", stream=terminal, period_s=10.0, clock=clock)
    progress.pause("compiling the kernel")
    assert "compiling the kernel" in terminal.getvalue()
    progress.resume()
    progress.update_to(400.0)
    progress.close()
    assert "elapsed" not in terminal.getvalue()


def test_progress_never_goes_back_nor_past_its_total():
    progress, _, _ = _log_progress()
    progress.update_to(300.0)
    progress.update_to(200.0)
    assert progress.done == 300.0
    progress.update_to(900.0)
    assert progress.done == 400.0


def test_a_terminal_gets_a_bar_redrawn_in_place_and_no_log_lines():
    clock, terminal = Clock(), Terminal()
    progress = Progress(400.0, "paper8 swarm", "sim s", stream=terminal, period_s=10.0, clock=clock)
    clock.now_s = 20.0
    progress.update_to(200.0)
    progress.close()
    assert "\r" in terminal.getvalue()
    assert "elapsed" not in terminal.getvalue()


def test_work_of_no_size_is_refused():
    with pytest.raises(ValueError, match="positive"):
        Progress(0, "empty", "step")


@pytest.mark.slow
def test_a_batch_run_writing_to_a_file_logs_lines_not_a_bar(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "batch", "config/paper8.toml", "--out", str(tmp_path),
         "--duration", "20", "--no-plots"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    assert "paper8 batch: 2000/2000 step (100 %), done in" in done.stderr
