"""Where the tests find the real ArduPlane SITL firmware: ``../shared/ardupilot/arduplane`` from
the repository's root (the project's convention; users pass their own build's path). A test
that needs it and does not find it fails (:func:`firmware_binary` raises), it never skips."""

from __future__ import annotations

from pathlib import Path

from sim_bridge.arduplane_firmware import check_binary
from tests.conftest import ROOT

FIRMWARE = ROOT / "../shared/ardupilot/arduplane"


def firmware_binary() -> Path:
    """The firmware's path, or FirmwareNotFound naming it."""
    return check_binary(FIRMWARE.resolve())
