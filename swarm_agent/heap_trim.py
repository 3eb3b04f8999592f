"""An agent process's free heap memory given back to the system, every few seconds.

After a stall (the process frozen, or starved of its core) an agent reads seconds of backlog at
once: its live memory rises by 10–15 MB for a moment and falls back, but the C allocator keeps
what was freed in its arenas, and the process stays 10–30 MB above what it uses for as long as
it flies (docs/faults.md "Soak, measured"). glibc's ``malloc_trim(0)`` returns the whole free
pages of every arena. Where the C library has no ``malloc_trim`` (musl, macOS) nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import threading
from typing import Callable

log = logging.getLogger(__name__)

HEAP_TRIM_PERIOD_S = 10.0  # wall seconds between trims: a stall's residue lasts no longer


def load_malloc_trim() -> Callable[[int], int] | None:
    """The C library's ``malloc_trim(pad)``, or None if it has none."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


class HeapTrimmer:
    """``malloc_trim(0)`` every ``period_s`` on a thread of its own, from ``start()`` to
    ``stop()``. The control loop does not wait for it: ctypes lets go of the GIL for the call,
    and the allocator locks one arena at a time. ``trims`` counts the calls made."""

    def __init__(self, period_s: float = HEAP_TRIM_PERIOD_S,
                 malloc_trim: Callable[[int], int] | None = None):
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self._malloc_trim = malloc_trim if malloc_trim is not None else load_malloc_trim()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.trims = 0

    def start(self) -> bool:
        """False, and no thread, where the C library has no ``malloc_trim``."""
        if self._malloc_trim is None:
            log.info("no malloc_trim in this C library: freed heap memory stays with the process")
            return False
        self._thread = threading.Thread(target=self._run, name="heap-trim", daemon=True)
        self._thread.start()
        return True

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self._malloc_trim(0)
            self.trims += 1

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None


__all__ = ["HEAP_TRIM_PERIOD_S", "HeapTrimmer", "load_malloc_trim"]
