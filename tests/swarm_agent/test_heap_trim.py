"""An agent process gives its free heap memory back to the system while it flies."""

from __future__ import annotations

import threading

import pytest

from swarm_agent import heap_trim
from swarm_agent.heap_trim import HeapTrimmer, load_malloc_trim

glibc = pytest.mark.skipif(load_malloc_trim() is None, reason="the C library has no malloc_trim")


def _resident_mib() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024


@glibc
def test_malloc_trim_gives_back_the_free_pages_a_burst_left_in_a_threads_arena():
    kept: list[bytes] = []

    def burst():  # 64 MB in 4 KB blocks from a thread's own arena, one block in 16 kept
        blocks = [bytes(4000) for _ in range(16_000)]
        kept.extend(blocks[::16])

    thread = threading.Thread(target=burst)
    thread.start()
    thread.join()
    held = _resident_mib()
    load_malloc_trim()(0)
    assert held - _resident_mib() > 20.0
    assert len(kept) == 1000


@glibc
def test_the_trimmer_trims_every_period_until_stopped():
    real, calls, twice = load_malloc_trim(), [], threading.Event()

    def trim(pad: int) -> int:
        calls.append(pad)
        if len(calls) == 2:
            twice.set()
        return real(pad)

    trimmer = HeapTrimmer(period_s=0.01, malloc_trim=trim)
    assert trimmer.start()
    assert twice.wait(10.0)
    trimmer.stop()
    stopped_at = len(calls)
    assert calls[:2] == [0, 0] and trimmer.trims == stopped_at
    assert not any(t.name == "heap-trim" for t in threading.enumerate())


def test_where_the_c_library_has_no_malloc_trim_the_trimmer_starts_no_thread(monkeypatch):
    monkeypatch.setattr(heap_trim, "load_malloc_trim", lambda: None)
    trimmer = HeapTrimmer()
    assert not trimmer.start()
    trimmer.stop()
    assert trimmer.trims == 0


@pytest.mark.parametrize("period_s", [0.0, -1.0, float("nan")])
def test_a_period_that_is_not_positive_is_refused_by_name(period_s):
    with pytest.raises(ValueError, match="period_s must be > 0"):
        HeapTrimmer(period_s)
