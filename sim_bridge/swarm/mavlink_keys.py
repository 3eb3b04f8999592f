"""MAVLink 2 signing in a swarm run: each aircraft's autopilot and agent share a key of their own.

Every run makes a fresh passphrase per aircraft and derives its key as SHA-256 of it, as MAVProxy
(``signing key PASSPHRASE``) and Mission Planner derive theirs, so that an operator's ground
station can be given the passphrase. The keys are written (``mavlink-<id>.key``, 64 hex digits,
mode 0600) into the run's private directory, which the run removes when it stops: our SITL keeps
its aircraft's key there (``--signing-key-store``, where SETUP_SIGNING would put it), the agent
reads it (``--signing-key-file``, or the agent host's ``--mavlink-keys``).
"""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Iterable
from pathlib import Path

from swarm_agent.config.signing_key import write_key_file

KEY_FILE = "mavlink-{}.key"
SITL_KEY_STORE = "mavlink-{sysid}.key"  # our SITL's --signing-key-store template: one file per aircraft


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key a ground station derives from ``passphrase`` (SHA-256 of its ASCII)."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def key_path(directory: Path, vehicle_id: int) -> Path:
    return Path(directory) / KEY_FILE.format(vehicle_id)


def generate_mavlink_keys(vehicle_ids: Iterable[int], directory: Path) -> dict[int, str]:
    """A fresh passphrase per vehicle and its key in ``directory`` (made owner-only); the
    passphrases by vehicle id."""
    directory = Path(directory)
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    passphrases = {}
    for vid in vehicle_ids:
        passphrases[vid] = secrets.token_hex(16)
        write_key_file(key_path(directory, vid), key_from_passphrase(passphrases[vid]))
    return passphrases


__all__ = ["KEY_FILE", "SITL_KEY_STORE", "generate_mavlink_keys", "key_from_passphrase", "key_path"]
