"""Reads the firmware's full parameter set from an ArduPlane SITL executable into the table our
SITL offers (``sim_bridge/sitl/arduplane_params.csv``, read by ``sim_bridge.sitl.firmware_params``).

    python -m sim_bridge.firmware.parameters --arduplane PATH
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, free_instance
from sim_bridge.sitl.firmware_params import TABLE


def capture(binary: Path, out: Path = TABLE, wall_s: float = 120.0) -> int:
    """Boot the firmware, list its parameters (PARAM_REQUEST_LIST, missing indices asked again
    by index) and write them to ``out``; returns how many."""
    with FirmwareSitl(FirmwareOptions(binary, instance=free_instance(80), speedup=10.0)) as sitl:
        conn = sitl.connect()
        conn.wait_heartbeat(timeout=30)
        conn.mav.param_request_list_send(1, 1)
        found: dict[int, tuple[str, int, float]] = {}
        count = None
        deadline = time.monotonic() + wall_s
        last_ask = time.monotonic()
        while time.monotonic() < deadline and (count is None or len(found) < count):
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if m is not None:
                count = m.param_count
                found[m.param_index] = (m.param_id, m.param_type, m.param_value)
            elif count is not None and time.monotonic() - last_ask > 1.0:
                for index in (i for i in range(count) if i not in found):
                    conn.mav.param_request_read_send(1, 1, b"", index)
                last_ask = time.monotonic()
        if count is None or len(found) < count:
            raise RuntimeError(f"read {len(found)} of {count} parameters")
    with open(out, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        for index in range(count):
            name, kind, value = found[index]
            writer.writerow([name, kind, repr(float(value))])
    return count


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="read the firmware's parameters into " + TABLE.name)
    p.add_argument("--arduplane", required=True, type=Path)
    args = p.parse_args(argv)
    print(f"{capture(args.arduplane)} parameters written to {TABLE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
