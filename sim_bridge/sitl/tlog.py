"""Telemetry log in the usual .tlog layout: big-endian uint64 Unix microseconds, then the frame.

Timestamps are simulated Unix time, like everything else the SITL reports.
"""

from __future__ import annotations

import struct

_STAMP = struct.Struct(">Q")


class Tlog:
    def __init__(self, path: str) -> None:
        self._f = open(path, "ab")

    def write(self, unix_us: int, frame: bytes) -> None:
        self._f.write(_STAMP.pack(unix_us) + frame)

    def close(self) -> None:
        self._f.close()
