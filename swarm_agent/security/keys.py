"""The swarm's peer-state keys on disk: each vehicle's Ed25519 secret, and the roster of every
vehicle's public key that receivers check signatures against.

A vehicle's key file (``vehicle-<id>.key``, TOML, readable by its owner only)::

    vehicle_id = 3
    ed25519_seed_hex = "<64 hex digits>"

The roster (``roster.toml``, public; every agent and ground station holds the same one)::

    revoked = [5]            # ids whose states are refused, key or not
    [public_keys]
    1 = "<64 hex digits>"

A vehicle missing from ``public_keys`` is unknown: its states are refused as ``unknown_key``.
Revoking a vehicle (a lost or captured aircraft) is listing it in ``revoked``, or taking its key
out; agents pick the new roster up while they fly (``RosterFile``).
"""

from __future__ import annotations

import logging
import os
import stat
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import nacl.signing

from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.messages import MAX_VEHICLE_ID

log = logging.getLogger("swarm_agent.security")

KEY_BYTES = 32  # Ed25519 seed and public key


def _parse_key_hex(value: object, where: str, problems: list[Violation]) -> bytes | None:
    try:
        key = bytes.fromhex(value) if isinstance(value, str) else None
    except ValueError:
        key = None
    if key is None or len(key) != KEY_BYTES:
        problems.append(Violation("key_hex", f"{where}: must be {2 * KEY_BYTES} hex digits ({KEY_BYTES} bytes)"))
        return None
    return key


def _vehicle_id(value: object, where: str, problems: list[Violation]) -> int | None:
    if isinstance(value, str) and value.isdigit() and not value.startswith("0"):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_VEHICLE_ID:
        problems.append(Violation("vehicle_id", f"{where}: a vehicle id 1..{MAX_VEHICLE_ID}, got {value!r}"))
        return None
    return value


def _read_toml(path: Path, what: str) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError([Violation("file", f"{what} {path}: {exc.strerror or exc}")], str(path)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError([Violation("toml", f"{what} {path}: {exc}")], str(path)) from None


@dataclass(frozen=True)
class Roster:
    """Every vehicle's public key, and the ids refused whatever their key."""

    public_keys: Mapping[int, bytes]
    revoked: frozenset[int] = frozenset()

    def verify_key(self, vehicle_id: int) -> bytes | None:
        """The key a state of this vehicle must be signed with; None if unknown or revoked."""
        return None if vehicle_id in self.revoked else self.public_keys.get(vehicle_id)

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str = "roster") -> "Roster":
        problems: list[Violation] = []
        problems += [Violation("unknown_key", f"{source}: {k}: unknown key (allowed: public_keys, revoked)")
                     for k in sorted(set(raw) - {"public_keys", "revoked"})]
        table = raw.get("public_keys", {})
        keys: dict[int, bytes] = {}
        if not isinstance(table, Mapping):
            problems.append(Violation("public_keys", f"{source}: public_keys must be a table of id = key"))
            table = {}
        for name, value in table.items():
            vid = _vehicle_id(name, f"{source}: public_keys.{name}", problems)
            key = _parse_key_hex(value, f"{source}: public_keys.{name}", problems)
            if vid is not None and key is not None:
                keys[vid] = key
        revoked_raw = raw.get("revoked", [])
        if not isinstance(revoked_raw, list):
            problems.append(Violation("revoked", f"{source}: revoked must be a list of vehicle ids"))
            revoked_raw = []
        revoked = {vid for i, v in enumerate(revoked_raw)
                   if (vid := _vehicle_id(v, f"{source}: revoked[{i}]", problems)) is not None}
        if problems:
            raise ConfigError(problems, source)
        return cls(keys, frozenset(revoked))

    def to_toml(self) -> str:
        lines = ["# Public keys of the swarm's vehicles (Ed25519): states not signed by their vehicle's key are",
                 "# refused. List a lost or captured vehicle in `revoked`.",
                 f"revoked = [{', '.join(str(v) for v in sorted(self.revoked))}]", "", "[public_keys]"]
        lines += [f'{vid} = "{key.hex()}"' for vid, key in sorted(self.public_keys.items())]
        return "\n".join(lines) + "\n"


def load_roster(path: str | Path) -> Roster:
    path = Path(path)
    return Roster.from_mapping(_read_toml(path, "roster"), str(path))


class RosterFile:
    """A roster file watched for changes, so that a revocation reaches agents in flight.

    ``current()`` looks at the file at most every ``check_period_s`` (monotonic seconds) and
    reloads it when its modification time or size changed; ``force`` reloads it now, changed or
    not (a router's SIGHUP). A changed file that does not load is
    not taken: the roster in use stays, and ``refused`` counts the attempt (a half-written file
    must neither open the swarm to every key nor close it to every peer).
    """

    def __init__(self, path: str | Path, check_period_s: float = 1.0, clock=time.monotonic):
        self.path = Path(path)
        self.check_period_s = check_period_s
        self._clock = clock
        self._roster = load_roster(self.path)
        self._signature = self._stat()
        self._next_check_s = clock() + check_period_s
        self.reloads = 0
        self.refused = 0

    def _stat(self) -> tuple[int, int] | None:
        try:
            st = self.path.stat()
        except OSError:
            return None
        return st.st_mtime_ns, st.st_size

    def current(self, force: bool = False) -> Roster:
        now = self._clock()
        if now < self._next_check_s and not force:
            return self._roster
        self._next_check_s = now + self.check_period_s
        signature = self._stat()
        if signature == self._signature and not force:
            return self._roster
        self._signature = signature
        try:
            self._roster = load_roster(self.path)
        except ConfigError as exc:
            self.refused += 1
            log.error("roster %s changed but is refused; the roster in use stays: %s", self.path, exc)
        else:
            self.reloads += 1
            log.warning("roster %s reloaded: %d public keys, revoked %s", self.path, len(self._roster.public_keys),
                        sorted(self._roster.revoked))
        return self._roster


@dataclass(frozen=True)
class VehicleKey:
    """One vehicle's secret signing key."""

    vehicle_id: int
    seed: bytes

    def __post_init__(self) -> None:
        if len(self.seed) != KEY_BYTES:
            raise ValueError(f"an Ed25519 seed is {KEY_BYTES} bytes, got {len(self.seed)}")

    @property
    def public_key(self) -> bytes:
        return bytes(nacl.signing.SigningKey(self.seed).verify_key)

    @classmethod
    def generate(cls, vehicle_id: int) -> "VehicleKey":
        return cls(vehicle_id, os.urandom(KEY_BYTES))

    def to_toml(self) -> str:
        return (f"# Vehicle {self.vehicle_id}'s peer-state signing key. Secret: keep it on that aircraft only.\n"
                f"vehicle_id = {self.vehicle_id}\n"
                f'ed25519_seed_hex = "{self.seed.hex()}"\n')


def load_vehicle_key(path: str | Path, vehicle_id: int) -> VehicleKey:
    """Read a vehicle's key; refused if others may read the file or it is another vehicle's."""
    path = Path(path)
    where = f"peer key {path}"
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise ConfigError([Violation("file", f"{where}: {exc.strerror or exc}")], str(path)) from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError([Violation("key_permissions", f"{where}: readable by others (mode {stat.S_IMODE(mode):o}); "
                                                        f"a secret key must be mode 600 (chmod 600 {path})")], str(path))
    raw = _read_toml(path, "peer key")
    problems = [Violation("unknown_key", f"{where}: {k}: unknown key (allowed: vehicle_id, ed25519_seed_hex)")
                for k in sorted(set(raw) - {"vehicle_id", "ed25519_seed_hex"})]
    vid = _vehicle_id(raw.get("vehicle_id"), f"{where}: vehicle_id", problems)
    seed = _parse_key_hex(raw.get("ed25519_seed_hex"), f"{where}: ed25519_seed_hex", problems)
    if vid is not None and vid != vehicle_id:
        problems.append(Violation("key_vehicle", f"{where}: the key of vehicle {vid}, not of vehicle {vehicle_id}"))
    if problems:
        raise ConfigError(problems, str(path))
    return VehicleKey(vehicle_id, seed)


def write_private(path: Path, text: str) -> None:
    """Write ``path`` readable by its owner only (never wider, even for an instant)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(text)


def generate_keys(vehicle_ids: Iterable[int], out_dir: str | Path) -> Roster:
    """A fresh key per vehicle (``vehicle-<id>.key``, mode 600) and their roster (``roster.toml``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    keys = [VehicleKey.generate(vid) for vid in sorted(set(vehicle_ids))]
    for key in keys:
        write_private(out / f"vehicle-{key.vehicle_id}.key", key.to_toml())
    roster = Roster({k.vehicle_id: k.public_key for k in keys})
    (out / "roster.toml").write_text(roster.to_toml(), encoding="utf-8")
    return roster


__all__ = ["KEY_BYTES", "Roster", "RosterFile", "VehicleKey", "generate_keys", "load_roster", "load_vehicle_key",
           "write_private"]
