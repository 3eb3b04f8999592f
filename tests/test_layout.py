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


def _layout_tree() -> list[str]:
    """The code block of docs/architecture.md's "Layout" section, line by line."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    return section.split("```\n", 2)[1].splitlines()


def _named_in_tree(lines: list[str]) -> dict[str, set[str]]:
    """Each directory of the tree (``sim_bridge/batch``) and the words written in its block: its
    own line, the files listed at the next depth and every continuation line, not its subdirectories'."""
    named: dict[str, set[str]] = {}
    stack: list[tuple[int, str]] = []  # (depth, directory)
    for line in lines:
        indent = len(line) - len(line.lstrip())
        token = line.split()[0] if line.strip() else ""
        continuation = bool(stack) and indent > 2 * len(stack)
        if not continuation:
            depth = indent // 2
            del stack[depth:]
            if token.endswith("/"):
                stack.append((depth, "/".join([d for _, d in stack] + [token.rstrip("/")])))
        owner = stack[-1][1] if stack else ""
        named.setdefault(owner, set()).update(re.findall(r"\w+", line))
    return named


@pytest.mark.parametrize("path", [p for package in PACKAGES for p in _modules(package) if p.name != "__init__.py"],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_module_is_where_the_architecture_note_says(path):
    named = _named_in_tree(_layout_tree())
    directory = str(path.parent.relative_to(ROOT))
    assert directory in named, f"docs/architecture.md's layout has no {directory}/"
    assert path.stem in named[directory], f"docs/architecture.md's layout does not name {path.stem} in {directory}/"


def test_the_readme_carries_no_second_layout_tree():
    tree_line = re.compile(r"^\s*(swarm_agent|sim_bridge|tests|benchmarks)/\s{2,}\S", re.M)
    assert not tree_line.search((ROOT / "README.md").read_text())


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


def _module_name(path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Each package module and the package modules it imports anywhere (at the top, in a
    function, or for types only)."""
    modules = {_module_name(p): p for package in PACKAGES for p in _modules(package)}
    graph = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names if alias.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for alias in node.names:
                    full = f"{node.module}.{alias.name}"
                    found.add(full if full in modules else node.module)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` (its nodes in order), or [] where it has none."""
    state: dict[str, int] = {}  # 1: on the path being walked, 2: done

    def walk(node, path):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := walk(nxt, path + [nxt])):
                return found
        state[node] = 2
        return []

    for start in sorted(graph):
        if start not in state and (found := walk(start, [start])):
            return found
    return []


def test_no_module_imports_itself_round_about():
    assert _cycle(_import_graph()) == []


ROOMS = ("batch", "campaign", "swarm", "agents", "firmware", "output", "cluster", "view", "sitl")


def test_the_rooms_of_sim_bridge_depend_one_way():
    def room(module: str) -> str:
        parts = module.split(".")
        return parts[1] if parts[0] == "sim_bridge" and len(parts) > 1 and parts[1] in ROOMS else module

    rooms: dict[str, set[str]] = {}
    for module, imported in _import_graph().items():
        rooms.setdefault(room(module), set()).update(room(m) for m in imported if room(m) != room(module))
    assert _cycle(rooms) == []


# The command-line programs (pyproject.toml's [project.scripts]): thin, on top, imported by nothing.
PROGRAMS = {"sim_bridge.cli", "sim_bridge.sitl.cli", "swarm_agent.cli", "swarm_agent.router", "swarm_agent.security.cli"}


def test_no_program_is_imported_as_a_library():
    assert not {(module, imported) for module, imports in _import_graph().items()
                for imported in imports & PROGRAMS}


NOTES = sorted(p for p in (ROOT / "docs").glob("*.md") if p.name != "README.md")


@pytest.mark.parametrize("note", NOTES, ids=lambda p: p.name)
def test_every_note_is_indexed_and_lists_its_sections(note):
    assert f"({note.name})" in (ROOT / "docs" / "README.md").read_text()
    text = note.read_text()
    sections = re.findall(r"^## (.+)$", text, re.M)
    contents = text.split("\n## ", 1)[0]
    assert not [s for s in sections if f"[{s}]" not in contents], "a section missing from the note's contents list"
