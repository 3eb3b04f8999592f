"""The firmware's full parameter set, for our SITL to offer as ArduPlane does: every name, type and
default value ArduPlane 4.6.3's SITL reports with its ``plane`` model's defaults (plane.parm),
kept in ``arduplane_params.csv`` beside this module (name, MAV_PARAM_TYPE, value; in the
firmware's index order). Our SITL's own parameters come first and win; the rest are stored and
reported, and change nothing in the flight model. ``python -m sim_bridge.firmware.parameters``
reads them again from a build.
"""

from __future__ import annotations

import csv
from functools import cache
from pathlib import Path

TABLE = Path(__file__).with_name("arduplane_params.csv")


@cache
def firmware_params() -> tuple[tuple[str, int, float], ...]:
    """(name, MAV_PARAM_TYPE, value) of every firmware parameter, in its index order."""
    with open(TABLE, newline="") as f:
        return tuple((name, int(kind), float(value)) for name, kind, value in csv.reader(f))
