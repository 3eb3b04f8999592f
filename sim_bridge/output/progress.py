"""Progress of long work, readable both on a terminal and in a log.

On a terminal, a tqdm bar redrawn in place. Anywhere else (a file, a pipe, CI's log), a bar's
carriage returns would pile up into one unreadable line, so :class:`Progress` prints instead a
plain line every ``period_s`` seconds of wall time, and a last one when the work ends:

    paper8 swarm: 120/400 sim s (30 %), 45 s elapsed, about 105 s left
    paper8 swarm: 400/400 sim s (100 %), done in 150 s
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

LOG_PERIOD_S = 10.0  # wall seconds between two progress lines in a log


def is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class Progress:
    """``total`` units of work named ``name``, advanced with :meth:`update_to`."""

    def __init__(self, total: float, name: str, unit: str, *, stream: TextIO | None = None,
                 period_s: float = LOG_PERIOD_S, clock: Callable[[], float] = time.monotonic):
        if not total > 0:
            raise ValueError(f"progress total must be positive, got {total!r}")
        self.total = total
        self.name = name
        self.unit = unit
        self.done = 0.0
        self._stream = sys.stderr if stream is None else stream
        self._period_s = period_s
        self._clock = clock
        self._started = clock()
        self._last_line = self._started
        self._closed = False
        self._bar = None
        if is_terminal(self._stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=name, unit=unit, mininterval=0.5, leave=True, file=self._stream)

    def update_to(self, done: float) -> None:
        """The work done so far (clipped to ``total``; never goes back)."""
        done = min(max(done, self.done), self.total)
        if self._bar is not None:
            self._bar.update(done - self.done)
        self.done = done
        now = self._clock()
        if self._bar is None and now - self._last_line >= self._period_s:
            self._last_line = now
            self._line(now)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        else:
            self._line(self._clock())

    def _line(self, now: float) -> None:
        elapsed = now - self._started
        head = (f"{self.name}: {self.done:.0f}/{self.total:.0f} {self.unit} "
                f"({100.0 * self.done / self.total:.0f} %)")
        if self._closed:
            tail = f"done in {elapsed:.0f} s" if self.done >= self.total else f"stopped after {elapsed:.0f} s"
        elif self.done > 0:
            tail = f"{elapsed:.0f} s elapsed, about {elapsed / self.done * (self.total - self.done):.0f} s left"
        else:
            tail = f"{elapsed:.0f} s elapsed"
        print(f"{head}, {tail}", file=self._stream, flush=True)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
