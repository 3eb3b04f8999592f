import os
import signal
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import (MAVLink 2 framing)
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"
# A run of two aircraft has every process up 0.9-1.1 s after its epoch is set here (1.0-1.5 s
# beside three busy loops; 3 runs each), so the tests start its simulated time 2 s after
# launch, not the default 4 (swarm-sim run --lead; a run ready late says so).
SMALL_SWARM_LEAD_S = 2.0


def sigint_as_from_a_terminal() -> None:
    """A child's ``preexec_fn``: SIGINT handled as a terminal's Ctrl-C is, whatever the suite runs
    under. A shell's background job inherits SIGINT ignored, and Python then never turns it into
    KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
sys.path.insert(0, str(ROOT))


def pytest_configure(config):
    from tests.firmware import find_defaults

    find_defaults()


def pytest_collection_modifyitems(config, items):
    from tests.firmware import SKIP_REASON, enabled

    if not enabled():
        skip = pytest.mark.skip(reason=SKIP_REASON)
        for item in items:
            if item.get_closest_marker("firmware"):
                item.add_marker(skip)
