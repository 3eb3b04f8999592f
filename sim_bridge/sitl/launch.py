"""Starting a SITL from another process: its command, and the lines it prints once it is ready.

The SITL prints one line per aircraft on its standard output when that aircraft's endpoint is
bound: ``SITL ready sysid=<id> endpoint=<url>``, with the real port when port 0 was asked for
(:data:`FREE_LOOPBACK_ENDPOINT`).
"""

from __future__ import annotations

import queue
import subprocess
import sys
import time
from collections.abc import Sequence

#: TCP on loopback at a port the system picks, read back from the ready line.
FREE_LOOPBACK_ENDPOINT = "tcpin:127.0.0.1:0"

_READY = "SITL ready"


def command(args: Sequence[str], python: str = sys.executable) -> list[str]:
    """``python -m sim_bridge.sitl.cli ARGS``."""
    return [python, "-m", "sim_bridge.sitl.cli", *args]


def ready_line(sysid: int, endpoint_url: str) -> str:
    return f"{_READY} sysid={sysid} endpoint={endpoint_url}"


def parse_ready_line(line: str) -> tuple[int, str] | None:
    """``(sysid, endpoint URL)`` of a ready line; None for any other line."""
    if not line.startswith(_READY):
        return None
    fields = dict(kv.split("=", 1) for kv in line.split()[2:])
    return int(fields["sysid"]), fields["endpoint"]


def read_ready_lines(lines: queue.Queue[str], proc: subprocess.Popen, count: int,
                     timeout_s: float = 30.0) -> dict[int, str]:
    """Endpoint URLs by system id from a SITL's standard output (``lines``, one line each), until
    ``count`` aircraft are ready, the process has exited or ``timeout_s`` wall seconds have passed."""
    urls: dict[int, str] = {}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and len(urls) < count:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            if proc.poll() is not None:
                break
            continue
        ready = parse_ready_line(line)
        if ready is not None:
            urls[ready[0]] = ready[1]
    return urls
