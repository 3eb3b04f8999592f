"""An aircraft's MAVLink 2 signing key, in a file of its own: 32 raw bytes or 64 hex digits,
readable by its owner only (as an SSH private key), never in the scenario every aircraft shares.

``read_key_file`` refuses (``ConfigError``, rule ``signing_key_file``) a file it cannot read, one
that group or others may read, and one that holds anything but a key; ``write_key_file`` writes
64 hex digits, mode 0600, replacing the file whole or not at all.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from swarm_agent.config.errors import ConfigError, Violation

KEY_BYTES = 32


def _refused(where: str, text: str) -> ConfigError:
    return ConfigError([Violation("signing_key_file", f"{where}: {text}")], "signing key")


def parse_key(data: bytes, where: str = "signing key") -> bytes:
    """The key in ``data``: exactly 32 bytes, or 64 hex digits (surrounding white space allowed)."""
    if len(data) == KEY_BYTES:
        key = data
    else:
        try:
            key = bytes.fromhex(data.decode("ascii").strip())
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_BYTES:
            raise _refused(where, f"must hold a {KEY_BYTES}-byte key: {KEY_BYTES} raw bytes or "
                                  f"{2 * KEY_BYTES} hex digits, got {len(data)} bytes of something else")
    if not any(key):
        raise _refused(where, "an all-zero key means no signing to ArduPilot; not a key")
    return key


def read_key_file(path: str | os.PathLike, where: str = "agent.signing_key_file") -> bytes:
    """The key in the file at ``path``; ``where`` names the setting that gave it, for the refusal."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise _refused(where, f"{path} may be read or written by group or others (mode "
                                  f"{stat.S_IMODE(mode):04o}): a key file must be its owner's only (chmod 600)")
        data = path.read_bytes()
    except OSError as exc:
        raise _refused(where, f"cannot read {path}: {exc.strerror or exc}") from exc
    return parse_key(data, f"{where} ({path})")


def write_key_file(path: str | os.PathLike, key: bytes) -> None:
    """Write ``key`` as 64 hex digits, mode 0600: a new file renamed over ``path``."""
    parse_key(key)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(key.hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def new_key() -> bytes:
    """A fresh key from the operating system's random source."""
    return secrets.token_bytes(KEY_BYTES)
