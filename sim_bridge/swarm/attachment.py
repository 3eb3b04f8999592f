"""How others attach to a running swarm (``swarm-sim view --live``): ``swarm-sim run`` writes
the ``Attachment`` as ``logs/view.json`` at start-up, with the viewer's Zenoh settings beside it."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from swarm_agent.config.zenoh_settings import ZenohSettings, write_zenoh_settings

ATTACHMENT_FILE = "view.json"  # in a swarm run's logs/
VIEWER_ZENOH_FILE = "zenoh-viewer.toml"
ATTACHMENT_SCHEMA = 1


class AttachError(ValueError):
    """What a viewer needs to attach is missing or wrong: ``what`` names it."""

    def __init__(self, what: str, reason: str):
        super().__init__(f"{what}: {reason}")
        self.what, self.reason = what, reason


@dataclass(frozen=True)
class Attachment:
    """How to reach a running swarm and judge what it says."""

    config: str  # the scenario file
    overrides: tuple[str, ...]  # its --set overrides
    swarm_id: str
    zenoh: str | None  # the viewer's Zenoh settings file (a client of the observer's session or of the router)
    peer_roster: str | None  # None: states are unsigned
    epoch_unix_s: float | None  # swarm time of simulated t = 0; None: the first state heard
    duration_s: float | None = None
    connect: str | None = None  # instead of ``zenoh``: an endpoint to connect to as a client

    def __post_init__(self):
        if not self.swarm_id:
            raise AttachError("swarm_id", "empty")
        if (self.zenoh is None) == (self.connect is None):
            raise AttachError("zenoh/connect", "one of the two: where the swarm's sessions are reached")
        if self.epoch_unix_s is not None and not math.isfinite(self.epoch_unix_s):
            raise AttachError("epoch_unix_s", f"must be finite, got {self.epoch_unix_s!r}")

    def write(self, path: str | Path) -> None:
        data = {"schema": ATTACHMENT_SCHEMA, "config": self.config, "overrides": list(self.overrides),
                "swarm_id": self.swarm_id, "zenoh": self.zenoh, "connect": self.connect, "peer_roster": self.peer_roster,
                "epoch_unix_s": self.epoch_unix_s, "duration_s": self.duration_s}
        Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")

    @classmethod
    def read(cls, out_dir: str | Path) -> "Attachment":
        """From a swarm run's output directory (or its ``logs/``, or the file itself)."""
        path = Path(out_dir)
        for candidate in (path / "logs" / ATTACHMENT_FILE, path / ATTACHMENT_FILE, path):
            if candidate.is_file():
                path = candidate
                break
        else:
            raise AttachError(str(out_dir), f"no logs/{ATTACHMENT_FILE}: is a swarm run writing there?")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise AttachError(str(path), f"unreadable: {exc}") from None
        if data.get("schema") != ATTACHMENT_SCHEMA:
            raise AttachError(str(path), f"schema {data.get('schema')!r}, expected {ATTACHMENT_SCHEMA}")
        try:
            return cls(config=data["config"], overrides=tuple(data["overrides"]), swarm_id=data["swarm_id"],
                       zenoh=data["zenoh"], connect=data.get("connect"), peer_roster=data["peer_roster"],
                       epoch_unix_s=data["epoch_unix_s"], duration_s=data.get("duration_s"))
        except KeyError as exc:
            raise AttachError(str(path), f"no {exc.args[0]!r}") from None


def write_attachment(logs_dir: Path, *, config: Path, overrides: Sequence[str], swarm_id: str,
                     settings: ZenohSettings, roster: Path | None, epoch_unix_s: float | None,
                     duration_s: float) -> Path:
    """A swarm run's ``logs/view.json`` and the viewer's Zenoh settings beside it."""
    zenoh_file = logs_dir / VIEWER_ZENOH_FILE
    write_zenoh_settings(zenoh_file, settings)
    path = logs_dir / ATTACHMENT_FILE
    Attachment(config=str(Path(config).resolve()), overrides=tuple(overrides), swarm_id=swarm_id,
               zenoh=str(zenoh_file.resolve()), peer_roster=None if roster is None else str(roster),
               epoch_unix_s=epoch_unix_s, duration_s=duration_s).write(path)
    return path


