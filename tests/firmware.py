"""The firmware tier: the tests that fly the real ArduPlane SITL firmware.

They run where ``ARDUPLANE_SITL`` names an ArduPlane 4.6.x SITL executable, with its model's
defaults from ``ARDUPLANE_DEFAULTS``, else the ``plane.parm`` beside it, else the one kept beside
the checkout in ``../shared/ardupilot/`` when that exists. Without ``ARDUPLANE_SITL`` they are
skipped with :data:`SKIP_REASON`; with it set to a path that does not run they fail, naming it.

A test joins the tier with ``@pytest.mark.firmware``; a parametrisation over autopilots takes
:data:`ARDUPLANE` in place of ``"arduplane"``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from sim_bridge.firmware.process import DEFAULTS_ENV, DEFAULTS_NAME, SITL_ENV, check_binary
from tests.conftest import ROOT

SKIP_REASON = (f"firmware tier: set {SITL_ENV} to an ArduPlane 4.6.x SITL executable to fly these "
               f"(scripts/test -m firmware; docs/mavlink.md)")
ARDUPLANE = pytest.param("arduplane", marks=pytest.mark.firmware, id="arduplane")
BESIDE_THE_CHECKOUT = ROOT / "../shared/ardupilot" / DEFAULTS_NAME


def enabled() -> bool:
    return bool(os.environ.get(SITL_ENV))


def firmware_binary() -> Path:
    """The firmware's path from ``ARDUPLANE_SITL``, or FirmwareNotFound naming it."""
    if not enabled():
        pytest.skip(SKIP_REASON)
    return check_binary(Path(os.environ[SITL_ENV]).resolve())


def find_defaults() -> None:
    """Set ``ARDUPLANE_DEFAULTS`` to the copy beside the checkout where the executable has none
    beside it, for this process and every one it starts."""
    if enabled() and not os.environ.get(DEFAULTS_ENV):
        beside = Path(os.environ[SITL_ENV]).resolve().parent / DEFAULTS_NAME
        if not beside.is_file() and BESIDE_THE_CHECKOUT.is_file():
            os.environ[DEFAULTS_ENV] = str(BESIDE_THE_CHECKOUT.resolve())
