"""Fuzz target: the configuration loaders, on scenario files, campaign specs and Zenoh settings.

The first byte picks the loader and the form of the input: TOML text (loaded from a file, as
the programs load it, with ``--set`` overrides for a scenario), or one of the repository's own
files parsed and then mutated: values replaced by any TOML value (numbers of every sign and
size, NaN and inf, strings, booleans, dates, arrays, tables), keys deleted or added. A loaded
scenario is also read the way its owners read it: ``[agent]``, ``[radio]``, ``[sitl]`` through
``swarm_sections`` (what ``swarm-sim check`` runs), ``[batch]``, ``[margins]``, ``[silence]``,
and its initial state.

Contract: a loaded configuration or the project's own error (``ConfigError``, each violation
naming its field; ``ZenohSettingsError`` or ``ValueError`` for Zenoh settings, as documented),
never another exception; a loaded scenario's numbers finite.
"""

from __future__ import annotations

import copy
import datetime
import math
import os
import tempfile
import tomllib
from pathlib import Path

import atheris

from sim_bridge.batch.silence import Silence
from sim_bridge.batch.simulate import batch_model, margin_settings
from sim_bridge.campaign.spec import load_spec, spec_from_dict
from sim_bridge.swarm.options import swarm_sections
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import initial_state, load_scenario, scenario_from_dict
from swarm_agent.config.zenoh_settings import (ZenohSettingsError, build_zenoh_config, load_zenoh_settings,
                                               zenoh_settings_from_mapping)
from tests.conftest import CONFIG

SCENARIOS = sorted(CONFIG.glob("*.toml"))
SPECS = sorted((CONFIG / "campaign").glob("*.toml"))
ZENOH = sorted((CONFIG / "zenoh").glob("*.toml"))
BASES = {kind: [tomllib.loads(p.read_text()) for p in paths]
         for kind, paths in (("scenario", SCENARIOS), ("campaign", SPECS), ("zenoh", ZENOH))}
KINDS = tuple(BASES)
WORDS = ("eq23", "eq9", "line", "circle", "polyline", "sum", "ccw", "cw", "switch", "wait", "peer", "client",
         "tcp/127.0.0.1:7447", "udp/[::1]:0", "unixsock-stream/x", "crossing", "head_on", "slow", "fast", "id", "",
         "1", "x" * 300, "é\u2028\x00")
SPECIAL = (0, -1, 1, 2, 255, 256, 2**31, 2**32, 2**63 - 1, -2**63, 0.0, -0.0, 0.5, 1e-300, 1e300, -1e300,
           math.nan, math.inf, -math.inf)
SET = "#--set "  # a comment line of a scenario's text that is also a --set override
# the runner's temporary directory (libFuzzer's exit skips every clean-up), else one of our own
_OWN_DIR = None if "FUZZ_TMPDIR" in os.environ else tempfile.TemporaryDirectory(prefix="fuzz-config-")
_DIR = os.environ.get("FUZZ_TMPDIR") or _OWN_DIR.name


def _config_error(exc: ConfigError) -> None:
    assert exc.violations and all(v.rule and v.message for v in exc.violations), exc


def scenario_loaded(load) -> None:
    """``load()`` gives a scenario or a ConfigError; a scenario, read by its owners, the same."""
    try:
        scenario = load()
    except ConfigError as exc:
        return _config_error(exc)
    for v in scenario.vehicles:
        assert all(map(math.isfinite, (*v.initial_position_m, v.initial_heading_rad))), v
    assert all(map(math.isfinite, (scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)))
    silence = dict(scenario.sections.get("silence", {}))
    for read in (lambda: swarm_sections(scenario), lambda: batch_model(scenario), lambda: margin_settings(scenario),
                 lambda: Silence.from_dict(silence), lambda: initial_state(scenario)):
        try:
            read()
        except ConfigError as exc:
            _config_error(exc)


def spec_loaded(load) -> None:
    try:
        load()
    except ConfigError as exc:
        _config_error(exc)


def zenoh_loaded(load) -> None:
    try:
        settings = load()
    except ValueError as exc:  # ZenohSettingsError among them, naming its field
        assert str(exc), exc
        return
    try:
        build_zenoh_config(settings)
    except ZenohSettingsError:
        pass


def _file(text: str) -> Path:
    path = Path(_DIR) / "input.toml"
    path.write_text(text, encoding="utf-8")
    return path


def any_value(fdp, depth: int = 0):
    """Any value TOML can hold."""
    kind = fdp.ConsumeIntInRange(0, 10 if depth < 3 else 7)
    if kind == 0:
        return SPECIAL[fdp.ConsumeIntInRange(0, len(SPECIAL) - 1)]
    if kind == 1:
        return fdp.ConsumeIntInRange(-2**63, 2**63 - 1)
    if kind == 2:
        return fdp.ConsumeFloat()
    if kind == 3:
        return WORDS[fdp.ConsumeIntInRange(0, len(WORDS) - 1)]
    if kind == 4:
        return fdp.ConsumeUnicodeNoSurrogates(fdp.ConsumeIntInRange(0, 24))
    if kind == 5:
        return fdp.ConsumeBool()
    if kind == 6:
        return datetime.date(2024, 1, 1 + fdp.ConsumeIntInRange(0, 27))
    if kind == 7:
        return []
    if kind == 8:
        return [any_value(fdp, depth + 1) for _ in range(fdp.ConsumeIntInRange(1, 3))]
    if kind == 9:
        return {}
    return {any_key(fdp, {}): any_value(fdp, depth + 1) for _ in range(fdp.ConsumeIntInRange(1, 3))}


def any_key(fdp, table: dict) -> str:
    """Mostly a key the table has; otherwise a word or any text."""
    keys = list(table)
    i = fdp.ConsumeIntInRange(0, len(keys) + 1)
    if i < len(keys):
        return keys[i]
    return WORDS[fdp.ConsumeIntInRange(0, len(WORDS) - 1)] if i == len(keys) else fdp.ConsumeUnicodeNoSurrogates(8)


def mutate(fdp, root: dict) -> dict:
    """Walk down from the root to a table or array and replace, delete or add one of its entries."""
    for _ in range(fdp.ConsumeIntInRange(1, 6)):
        node = root
        while True:
            if isinstance(node, dict):
                key = any_key(fdp, node)
                child = node.get(key)
            elif node:
                key = fdp.ConsumeIntInRange(0, len(node) - 1)
                child = node[key]
            else:
                break
            if isinstance(child, (dict, list)) and child and fdp.ConsumeIntInRange(0, 3):
                node = child
                continue
            if isinstance(node, dict) and key in node and fdp.ConsumeIntInRange(0, 7) == 0:
                del node[key]
            else:
                node[key] = any_value(fdp)
            break
    return root


def check(data: bytes) -> None:
    if not data:
        return
    kind, as_text = KINDS[data[0] % len(KINDS)], bool(data[0] & 0x80)
    if as_text:
        text = data[1:].decode("utf-8", "replace")
        path = _file(text)
        if kind == "scenario":
            overrides = [line.removeprefix(SET) for line in text.splitlines() if line.startswith(SET)]
            scenario_loaded(lambda: load_scenario(path, overrides))
        elif kind == "campaign":
            spec_loaded(lambda: load_spec(path))
        else:
            zenoh_loaded(lambda: load_zenoh_settings(path))
        return
    fdp = atheris.FuzzedDataProvider(data[1:])
    bases = BASES[kind]
    raw = mutate(fdp, copy.deepcopy(bases[fdp.ConsumeIntInRange(0, len(bases) - 1)]))
    if kind == "scenario":
        scenario_loaded(lambda: scenario_from_dict(raw))
    elif kind == "campaign":
        spec_loaded(lambda: spec_from_dict(raw))
    else:
        zenoh_loaded(lambda: zenoh_settings_from_mapping(raw))


def seeds() -> list[bytes]:
    """Each of the repository's files as text (a scenario with an override), and a mutation of
    each as a table."""
    out = []
    for i, kind in enumerate(KINDS):
        for path in {"scenario": SCENARIOS, "campaign": SPECS, "zenoh": ZENOH}[kind]:
            text = path.read_text()
            if kind == "scenario":
                text = f"{SET}swarm.sigma=0.2\n{text}"
            out.append(bytes([0x80 | i]) + text.encode())
        out += [bytes([i]) + bytes([k]) * 8 for k in range(len(BASES[kind]))]
    return out
