"""Progress of long work, readable both on a terminal and in a log.

On a terminal, a tqdm bar redrawn in place. Anywhere else (a file, a pipe, CI's log), a bar's
carriage returns would pile up into one unreadable line, so :class:`Progress` prints instead a
plain line every ``period_s`` seconds of wall time, and a last one when the work ends:

    paper8 swarm: 120/400 sim s (30 %), 45 s elapsed, about 105 s left
    paper8 swarm: 400/400 sim s (100 %), done in 150 s

Work that first waits on something else (the batch kernel compiled, say) says so at once with
:meth:`Progress.pause`; after :meth:`Progress.resume` the time left is estimated from the work
done since, not from a wait that will not come again:

    paper8 batch: 0/60000 step (0 %), compiling the batch kernel (once: numba caches it)
    paper8 batch: 500/60000 step (1 %), 25 s elapsed, about 1 s left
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
        self._pace_from = (self._started, 0.0)  # (time, work done) the time left is estimated from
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

    def pause(self, why: str) -> None:
        """The work waits, for ``why``: said at once (a line in a log, beside the bar on a terminal)."""
        now = self._clock()
        if self._bar is not None:
            self._bar.set_postfix_str(why)
        else:
            self._last_line = now
            self._line(now, why)

    def resume(self) -> None:
        """The work goes on: the time left is estimated from what is done from now on."""
        self._pace_from = (self._clock(), self.done)
        if self._bar is not None:
            self._bar.set_postfix_str("")
            self._bar.unpause()  # its rate, too, from now on

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        else:
            self._line(self._clock())

    def _line(self, now: float, why: str | None = None) -> None:
        elapsed = now - self._started
        head = (f"{self.name}: {self.done:.0f}/{self.total:.0f} {self.unit} "
                f"({100.0 * self.done / self.total:.0f} %)")
        since_s, done_then = self._pace_from
        if why is not None:
            tail = why
        elif self._closed:
            tail = f"done in {elapsed:.0f} s" if self.done >= self.total else f"stopped after {elapsed:.0f} s"
        elif self.done > done_then:
            left = (now - since_s) / (self.done - done_then) * (self.total - self.done)
            tail = f"{elapsed:.0f} s elapsed, about {left:.0f} s left"
        else:
            tail = f"{elapsed:.0f} s elapsed"
        print(f"{head}, {tail}", file=self._stream, flush=True)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
