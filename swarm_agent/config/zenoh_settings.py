"""Zenoh session settings: a small validated dataclass, file loading, and the ``zenoh.Config``.

Two topologies are supported (docs/zenoh.md, Sessions): *peers* in a mesh, each listening on an
explicit endpoint and connecting to the others (or to one seed with ``gossip`` on), and
*clients* in a star around a router. Multicast scouting is always off and the scouting delay
is 0, so a session opens in milliseconds and never scouts off-host.

``extra_json5`` carries any other Zenoh setting as ``{"path/of/key": value}`` (for example
``"transport/link/tx/lease": 4000`` or TLS keys); values are converted to JSON5 text. Keys the
dataclass fields own (mode, endpoints, scouting) cannot be set there.

Settings files are TOML (``.toml``) or JSON (``.json``) with the field names at top level or
inside a ``[zenoh]`` table.
"""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import zenoh

MODES = ("peer", "client")

# protocol/address[?metadata][#config]; address forms checked per protocol below
_ENDPOINT = re.compile(r"^(?P<proto>[a-z][a-z0-9-]*)/(?P<addr>[^?#]+)(?:[?#].*)?$")
_HOST_PORT = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.%a-z0-9]+\]|[A-Za-z0-9._-]+):(?P<port>\d{1,5})$")
_HOST_PORT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_PATH_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")

# Config keys owned by the dataclass fields or fixed by this module.
_RESERVED_KEYS = (
    "mode",
    "listen/endpoints",
    "connect/endpoints",
    "scouting/multicast/enabled",
    "scouting/gossip/enabled",
    "scouting/delay",
)


# A client's retries once its router drops it: the first after 100 ms, since a router that
# re-admits every session under a new access control is back within milliseconds
# (swarm_agent/transport/zenoh_router.py), then backing off to a second while it stays away.
# Zenoh's default waits a whole second first. ``extra_json5["connect/retry"]`` replaces it.
CLIENT_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2.0}


class ZenohSettingsError(ValueError):
    """Invalid Zenoh settings; ``field`` names the offending field."""

    def __init__(self, field_name: str, detail: str):
        self.field = field_name
        super().__init__(f"zenoh settings field {field_name!r}: {detail}")


def _check_endpoint(field_name: str, endpoint: Any, *, listening: bool) -> str:
    if not isinstance(endpoint, str):
        raise ZenohSettingsError(field_name, f"endpoint must be a string, got {endpoint!r}")
    m = _ENDPOINT.match(endpoint)
    if m is None:
        raise ZenohSettingsError(field_name, f"{endpoint!r} is not an endpoint like 'tcp/127.0.0.1:7447'")
    proto, addr = m["proto"], m["addr"]
    if proto in _HOST_PORT_PROTOCOLS:
        hp = _HOST_PORT.match(addr)
        if hp is None:
            raise ZenohSettingsError(field_name, f"{endpoint!r}: expected {proto}/<host>:<port>")
        port = int(hp["port"])
        if port > 65535 or (port == 0 and not listening):
            raise ZenohSettingsError(field_name, f"{endpoint!r}: port {port} out of range")
    elif proto not in _PATH_PROTOCOLS:
        raise ZenohSettingsError(field_name, f"{endpoint!r}: unknown protocol {proto!r}")
    return endpoint


@dataclass(frozen=True)
class ZenohSettings:
    mode: str = "peer"  # "peer" (mesh) or "client" (star around a router)
    listen: tuple[str, ...] = ()  # endpoints this session listens on (peer mode only)
    connect: tuple[str, ...] = ()  # endpoints to connect to: other peers, or the router
    gossip: bool = False  # peers learn of other peers through the ones they connect to
    extra_json5: Mapping[str, Any] = field(default_factory=dict)  # {"config/key/path": value}

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ZenohSettingsError("mode", f"{self.mode!r} is not one of {MODES}")
        for name, listening in (("listen", True), ("connect", False)):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise ZenohSettingsError(name, f"expected a list of endpoints, got {value!r}")
            checked = tuple(_check_endpoint(f"{name}[{i}]", e, listening=listening) for i, e in enumerate(value))
            object.__setattr__(self, name, checked)
        if not isinstance(self.gossip, bool):
            raise ZenohSettingsError("gossip", f"expected true or false, got {self.gossip!r}")
        if self.mode == "client":
            if not self.connect:
                raise ZenohSettingsError("connect", "client mode needs at least one router endpoint")
            if self.listen:
                raise ZenohSettingsError("listen", "a client does not listen; use peer mode or leave it empty")
        if not isinstance(self.extra_json5, Mapping):
            raise ZenohSettingsError("extra_json5", f"expected a table of key paths, got {self.extra_json5!r}")
        extra: dict[str, Any] = {}
        for key, value in self.extra_json5.items():
            fname = f"extra_json5[{key!r}]"
            if not isinstance(key, str) or not key or key.startswith("/") or key.endswith("/"):
                raise ZenohSettingsError(fname, "keys are config paths like 'transport/link/tx/lease'")
            if any(r == key or r.startswith(key + "/") for r in _RESERVED_KEYS):
                raise ZenohSettingsError(fname, "set by the mode/listen/connect/gossip fields or fixed; not here")
            try:
                json.dumps(value, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise ZenohSettingsError(fname, f"value is not JSON: {exc}") from None
            extra[key] = value
        object.__setattr__(self, "extra_json5", extra)

    def __hash__(self) -> int:  # extra_json5 is a dict
        return hash((self.mode, self.listen, self.connect, self.gossip, json.dumps(self.extra_json5, sort_keys=True)))


def build_zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """A fresh ``zenoh.Config`` for these settings (multicast scouting off, delay 0; a client
    retrying its router as ``CLIENT_RETRY`` says unless ``extra_json5`` says otherwise)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(settings.mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", json.dumps(settings.gossip))
    conf.insert_json5("scouting/delay", "0")
    if settings.mode == "client":
        conf.insert_json5("connect/retry", json.dumps(CLIENT_RETRY))
    for key, value in settings.extra_json5.items():
        try:
            conf.insert_json5(key, json.dumps(value))
        except Exception as exc:  # zenoh raises ZError for unknown keys or bad values
            detail = str(exc).split(" at /")[0]  # drop the Rust source location
            raise ZenohSettingsError(f"extra_json5[{key!r}]", detail) from None
    return conf


_FIELDS = tuple(f.name for f in fields(ZenohSettings))


def zenoh_settings_from_mapping(data: Mapping[str, Any]) -> ZenohSettings:
    """Settings from a parsed table; unknown keys are refused by name."""
    if "zenoh" in data and isinstance(data["zenoh"], Mapping):
        data = data["zenoh"]
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise ZenohSettingsError(unknown[0], f"unknown field (known: {', '.join(_FIELDS)})")
    return ZenohSettings(**data)


def write_zenoh_settings(path: str | Path, settings: ZenohSettings) -> None:
    """Write settings as a TOML file that ``load_zenoh_settings`` reads back."""
    import tomli_w

    data = {"mode": settings.mode, "listen": list(settings.listen), "connect": list(settings.connect),
            "gossip": settings.gossip, "extra_json5": dict(settings.extra_json5)}
    Path(path).write_text(tomli_w.dumps(data), encoding="utf-8")


def load_zenoh_settings(path: str | Path) -> ZenohSettings:
    """Read settings from a TOML or JSON file (by extension)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        elif suffix == ".json":
            data = json.loads(text)
        else:
            raise ValueError(f"{path}: expected a .toml or .json file")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a table of settings")
    return zenoh_settings_from_mapping(data)


__all__ = ["MODES", "ZenohSettings", "ZenohSettingsError", "build_zenoh_config", "load_zenoh_settings",
           "write_zenoh_settings", "zenoh_settings_from_mapping"]
