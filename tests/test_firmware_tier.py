"""The firmware tier (tests/firmware.py), as a user's clone meets it: skipped with one reason and
counted where no firmware is named, a failure naming the path where the one named does not run."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.firmware import SKIP_REASON

pytestmark = pytest.mark.slow

ONE_FIRMWARE_TEST = "tests/sim_bridge/firmware/test_process.py::test_heartbeat_identity"
ONE_PARAMETRISED = "tests/conformance/test_autopilot.py::test_an_unknown_command_is_unsupported"


def _pytest(*args: str, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k not in ("ARDUPLANE_SITL", "ARDUPLANE_DEFAULTS")}
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rs", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env={**base, **env})


def test_without_arduplane_sitl_the_firmware_tests_are_skipped_with_how_to_run_them():
    proc = _pytest(ONE_FIRMWARE_TEST, f"{ONE_PARAMETRISED}[arduplane]")
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert "2 skipped" in proc.stdout
    assert SKIP_REASON in proc.stdout


def test_the_firmware_marker_selects_the_tier_and_leaves_our_sitls_half_out():
    proc = _pytest("--collect-only", "-q", "-m", "firmware", "tests/conformance/test_autopilot.py")
    selected = [line for line in proc.stdout.splitlines() if "::" in line]
    assert selected and all("arduplane" in line.partition("[")[2] for line in selected), selected


def test_an_arduplane_sitl_that_does_not_exist_fails_naming_its_path(tmp_path):
    missing = tmp_path / "build" / "arduplane"
    proc = _pytest(ONE_FIRMWARE_TEST, ARDUPLANE_SITL=str(missing))
    assert proc.returncode == 1, proc.stdout[-2000:]
    assert "skipped" not in proc.stdout.splitlines()[-1]
    assert str(missing) in proc.stdout and "firmware not found" in proc.stdout


def test_an_arduplane_sitl_that_cannot_be_executed_fails_naming_its_path(tmp_path):
    plain = tmp_path / "arduplane"
    plain.write_text("")
    proc = _pytest(f"{ONE_PARAMETRISED}[arduplane]", ARDUPLANE_SITL=str(plain))
    assert proc.returncode == 1, proc.stdout[-2000:]
    assert str(plain) in proc.stdout and "not executable" in proc.stdout


def test_every_case_pinned_on_the_firmware_also_runs_on_our_sitl():
    proc = _pytest("--collect-only", "-q", "tests/conformance", "tests/swarm_agent/test_signing_setup.py",
                   "tests/swarm_agent/transport/test_link_signing.py", "tests/swarm_agent/transport/test_mission_download.py",
                   "tests/swarm_agent/agent/test_agent_mission.py")
    ids = [line for line in proc.stdout.splitlines() if "::" in line]
    on_firmware = [i for i in ids if "arduplane" in i.partition("[")[2]]
    assert len(on_firmware) >= 28
    assert not [i for i in on_firmware if i.replace("arduplane", "our_sitl") not in ids]
