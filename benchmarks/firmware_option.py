"""The ``--arduplane PATH`` option of the benchmarks that fly the real firmware: an ArduPlane 4.6.x
SITL executable, by default ``$ARDUPLANE_SITL``; without either, or with a path that does not run,
the benchmark refuses at once, naming what to give."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from sim_bridge.firmware.process import DEFAULTS_ENV, SITL_ENV, FirmwareNotFound, FirmwareOptions, check_firmware


def add_arduplane_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--arduplane", type=Path, default=os.environ.get(SITL_ENV), metavar="PATH",
                        help=f"an ArduPlane 4.6.x SITL executable (default: ${SITL_ENV}); its model's defaults "
                             f"(plane.parm) are ${DEFAULTS_ENV}, else the plane.parm beside it")


def arduplane_path(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path:
    """The checked, resolved path of ``--arduplane``; a usage error (exit 2) naming it otherwise."""
    if args.arduplane is None:
        parser.error(f"--arduplane: this benchmark flies the ArduPlane SITL firmware; give --arduplane PATH or set "
                     f"{SITL_ENV} to an ArduPlane 4.6.x SITL executable")
    try:
        return check_firmware(FirmwareOptions(Path(args.arduplane).resolve())).binary
    except FirmwareNotFound as exc:
        parser.error(f"--arduplane: {exc}")
