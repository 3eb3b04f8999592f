"""Our SITL's flight model against the real ArduPlane firmware: the same steps flown by both, the
model's parameters fitted to each (sim_bridge.firmware.calibration), side by side.

    python -m benchmarks.calibrate_flight_model --arduplane PATH [--speedup 10] [--figure F] [--json F]

The firmware flies ArduPlane's ``plane`` model with its own defaults (plane.parm: cruise 22 m/s,
ROLL_LIMIT_DEG 65); our SITL flies with the same cruise, airspeed range and roll limit, and its
current defaults for the rest (the parameters being fitted).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from pymavlink import mavutil

from benchmarks.firmware_option import add_arduplane_option, arduplane_path
from sim_bridge.firmware.calibration import Trace, fit, fly_steps
from sim_bridge.firmware.process import GCS_COMPONENT, GCS_SYSTEM, FirmwareOptions, FirmwareSitl, bring_up, free_instance
from sim_bridge.sitl import launch
from sim_bridge.sitl.model import ModelParams

CRUISE_M_S = 22.0  # plane.parm AIRSPEED_CRUISE
HOME = (51.5, -0.1, 50.0)
ALT_REL_M = 60.0
SYSID = 1


def fly_firmware(binary: Path, speedup: float, log_dir: Path) -> Trace:
    options = FirmwareOptions(binary, instance=free_instance(60), speedup=speedup, sysid=SYSID)
    with FirmwareSitl(options, log_dir / "arduplane.log") as sitl:
        conn = sitl.connect()
        bring_up(conn, sysid=SYSID, process=sitl, params={"TKOFF_ALT": ALT_REL_M})
        return fly_steps(conn, SYSID, CRUISE_M_S, HOME[2] + ALT_REL_M)


def fly_ours(speedup: float, log_dir: Path) -> Trace:
    cmd = launch.command([
        "--speedup", f"{speedup:g}", "--sysid", str(SYSID), "--endpoint", launch.FREE_LOOPBACK_ENDPOINT,
        "--home", ",".join(map(str, HOME)), "--alt", str(ALT_REL_M), "--airspeed", str(CRUISE_M_S),
        "--airspeed-min", "10", "--airspeed-max", "30", "--bank-limit-deg", "65", "--armed", "--mode", "GUIDED",
    ])
    with open(log_dir / "our_sitl.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
        try:
            lines: queue.Queue[str] = queue.Queue()
            threading.Thread(target=lambda: [lines.put(x.strip()) for x in proc.stdout], daemon=True).start()
            url = launch.read_ready_lines(lines, proc, 1)[SYSID]
            conn = mavutil.mavlink_connection("tcp:" + url.split(":", 1)[1], source_system=GCS_SYSTEM,
                                              source_component=GCS_COMPONENT, retries=20)
            return fly_steps(conn, SYSID, CRUISE_M_S, HOME[2] + ALT_REL_M)
        finally:
            proc.terminate()
            proc.wait(timeout=10)


def figure(traces: dict[str, Trace], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    for name, tr in traces.items():
        a, b = tr.bank_segment
        t, u, bank, yr = tr.arrays("t_s", "bank_cmd_rad", "bank_rad", "yaw_rate_rad_s")
        seg = (t >= a) & (t <= b)
        axes[0].plot(t[seg] - a, [math.degrees(x) for x in bank[seg]], label=f"bank, {name}")
        axes[1].plot(t[seg] - a, yr[seg], label=f"yaw rate, {name}")
        ts, vs = tr.arrays("airspeed_t_s", "airspeed_m_s")
        tz, z = tr.arrays("alt_t_s", "alt_m")
        axes[2].plot(ts[ts > b] - b, vs[ts > b], label=f"airspeed, {name}")
        axes[2].plot(tz[tz > b] - b, z[tz > b] - HOME[2], "--", label=f"altitude above home, {name}")
    tr = next(iter(traces.values()))
    t, u = tr.arrays("t_s", "bank_cmd_rad")
    a, b = tr.bank_segment
    seg = (t >= a) & (t <= b)
    axes[0].step(t[seg] - a, [math.degrees(x) for x in u[seg]], "k:", where="post", label="setpoint")
    axes[0].set_ylabel("bank [deg]")
    axes[1].set_ylabel("yaw rate [rad/s]")
    axes[2].set_ylabel("m/s, m")
    axes[2].set_xlabel("seconds of autopilot time since the step began")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Roll steps, then airspeed and altitude steps: the firmware and our SITL")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arduplane_option(p)
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--figure", type=Path)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    binary = arduplane_path(p, args)
    with tempfile.TemporaryDirectory() as tmp:
        traces = {"firmware": fly_firmware(binary, args.speedup, Path(tmp)),
                  "ours": fly_ours(args.speedup, Path(tmp))}
    fits = {name: fit(tr).as_dict() for name, tr in traces.items()}
    defaults = ModelParams()
    print(f"{'':24s}{'firmware':>12s}{'ours':>12s}   our default")
    for key, default in (("roll_tc_s", defaults.roll_tc_s), ("roll_delay_s", defaults.roll_delay_s), ("roll_rms_deg", None),
                         ("turn_efficiency", defaults.turn_efficiency), ("turn_rate_rms_rad_s", None),
                         ("max_accel_m_s2", defaults.max_accel_m_s2), ("max_climb_m_s", defaults.max_climb_m_s)):
        print(f"{key:24s}{fits['firmware'][key]:12.3f}{fits['ours'][key]:12.3f}   {'' if default is None else default}")
    if args.figure:
        figure(traces, args.figure)
    if args.json:
        args.json.write_text(json.dumps(fits, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
