"""The architecture's rules, checked on the source: what may import what, and what docs say."""

from __future__ import annotations

import ast
import re
import subprocess

import pytest

from tests.conftest import ROOT

PACKAGES = ("swarm_agent", "sim_bridge")
# What the pure core may use: no sockets, processes, threads, clocks, files or transports.
CORE_ALLOWED = {"__future__", "dataclasses", "functools", "math", "types", "typing", "numpy", "scipy", "swarm_agent"}


def _modules(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def _imports(path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            out.add(node.module)
    return out


@pytest.mark.parametrize("path", _modules("swarm_agent"), ids=lambda p: str(p.relative_to(ROOT)))
def test_what_flies_never_imports_the_simulation(path):
    assert not {m for m in _imports(path) if m.split(".")[0] == "sim_bridge"}


@pytest.mark.parametrize("path", _modules("swarm_agent/core"), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_core_does_no_io(path):
    used = {m.split(".")[0] for m in _imports(path)}
    assert used <= CORE_ALLOWED, used - CORE_ALLOWED
    assert not {m for m in _imports(path) if m.startswith("swarm_agent.") and not m.startswith(
        ("swarm_agent.core", "swarm_agent.config.errors", "swarm_agent.messages"))}


def _sources():
    files = [p for package in PACKAGES for p in _modules(package)]
    files += sorted((ROOT / "tests").rglob("*.py")) + sorted((ROOT / "config").rglob("*.toml"))
    return files + [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_every_design_note_cited_exists():
    cited = {(p, m) for p in _sources() for m in re.findall(r"docs/[\w.-]+\.md", p.read_text())}
    assert cited, "nothing cites docs/"
    assert not [f"{p.relative_to(ROOT)} cites {m}" for p, m in cited if not (ROOT / m).is_file()]


# The one pointer outside, in the tests only: where a checkout with the project's shared files
# beside it finds the firmware's defaults (tests/firmware.py).
FIRMWARE_LOCATION = ROOT / "tests" / "firmware.py"


def test_nothing_points_outside_the_repository_but_the_tests_firmware_defaults():
    outside = re.compile(r"\.\./shared|\b(CONTROLLER|ZENOH|MAVLINK|RUN_OUTPUT|ARCHITECTURE|ARDUPLANE_AUDIT)\.md")
    assert not [str(p.relative_to(ROOT)) for p in _sources()
                if p not in (ROOT / "tests" / "test_layout.py", FIRMWARE_LOCATION) and outside.search(p.read_text())]


def _tracked_files():
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [ROOT / name for name in listed.decode().split("\0") if name and (ROOT / name).is_file()]


def test_no_file_outside_the_tests_names_the_shared_folder():
    assert not [str(p.relative_to(ROOT)) for p in _tracked_files()
                if not p.relative_to(ROOT).parts[0] == "tests" and b"../shared" in p.read_bytes()]


# ArduPilot's build tool, spelt so that this file does not name it either
BUILD_TOOL = bytes.fromhex("776166")


def test_nothing_says_how_to_build_the_firmware():
    assert not [str(p.relative_to(ROOT)) for p in _tracked_files() if BUILD_TOOL in p.read_bytes()]
