"""What the real ArduPlane SITL costs: CPU per instance at a speed-up, and the speed-up N
instances reach together on this machine.

    python -m benchmarks.bench_firmware --arduplane PATH [--window 15] [--json F]

Each instance is brought up to GUIDED in the air (loitering, no agent) at speed-up 10, then set
to the speed-up measured with SIM_SPEEDUP. Over a window of wall time the benchmark reads each
instance's CPU (``/proc/<pid>/stat``) and its simulated time (ATTITUDE's ``time_boot_ms``), and
prints CPU per instance (% of one core) and the speed-up reached (simulated / wall seconds),
the ratio to the one asked, and how far apart the instances' clocks drifted in the window.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from benchmarks.firmware_option import add_arduplane_option, arduplane_path
from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, bring_up, free_instance

TICKS = os.sysconf("SC_CLK_TCK")
CASES = ((1, 1.0), (1, 5.0), (1, 10.0), (2, 10.0), (2, 20.0), (2, 40.0), (4, 10.0), (4, 20.0))


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


class Clock(threading.Thread):
    """Follows one instance's time_boot_ms on its link."""

    def __init__(self, conn) -> None:
        super().__init__(daemon=True)
        self.conn, self.ms, self.stop = conn, 0, threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            m = self.conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
            if m is not None:
                self.ms = max(self.ms, m.time_boot_ms)


def measure(binary: Path, n: int, speedup: float, window_s: float, log_dir: Path) -> dict:
    sitls, conns, clocks = [], [], []
    instance = 70
    try:
        for k in range(n):
            instance = free_instance(instance)
            sitls.append(FirmwareSitl(FirmwareOptions(binary, instance=instance, speedup=10.0, sysid=k + 1),
                                      log_dir / f"fw-{n}-{speedup:g}-{k}.log").start())
            instance += 1
        conns = [s.connect() for s in sitls]
        threads = [threading.Thread(target=bring_up, args=(c,), kwargs={"sysid": k + 1, "process": s})
                   for k, (c, s) in enumerate(zip(conns, sitls))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for k, c in enumerate(conns):
            c.mav.command_long_send(k + 1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                                    1e5, 0, 0, 0, 0, 0)
            c.mav.param_set_send(k + 1, 1, b"SIM_SPEEDUP", speedup, mavlink.MAV_PARAM_TYPE_REAL32)
        clocks = [Clock(c) for c in conns]
        for c in clocks:
            c.start()
        time.sleep(3.0)  # the new speed-up settles
        wall0, sim0, cpu0 = time.monotonic(), [c.ms for c in clocks], [cpu_s(s.proc.pid) for s in sitls]
        time.sleep(window_s)
        wall = time.monotonic() - wall0
        sim = [(c.ms - s0) / 1e3 for c, s0 in zip(clocks, sim0)]
        cpu = [(cpu_s(s.proc.pid) - c0) / wall for s, c0 in zip(sitls, cpu0)]
        reached = [s / wall for s in sim]
        return {"aircraft": n, "speedup_asked": speedup, "speedup_reached_min": min(reached),
                "speedup_reached_max": max(reached), "cpu_per_instance_pct": 100 * sum(cpu) / n,
                "clock_drift_s": max(sim) - min(sim), "window_wall_s": wall}
    finally:
        for c in clocks:
            c.stop.set()
            c.join()
        for c in conns:
            c.close()
        for s in sitls:
            s.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arduplane_option(p)
    p.add_argument("--window", type=float, default=15.0, help="wall seconds measured per case")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    binary = arduplane_path(p, args)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n, speedup in CASES:
            rows.append(measure(binary, n, speedup, args.window, Path(tmp)))
            r = rows[-1]
            print(f"{n} aircraft at x{speedup:g}: reached x{r['speedup_reached_min']:.2f}..x{r['speedup_reached_max']:.2f} "
                  f"({r['speedup_reached_min'] / speedup:.2f} of asked), CPU {r['cpu_per_instance_pct']:.1f} % of a core "
                  f"per instance, clocks {r['clock_drift_s'] * 1e3:.0f} ms apart after {r['window_wall_s']:.0f} s",
                  flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
