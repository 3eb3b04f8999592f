"""A running swarm as the viewer sees it: the observer's latest truth, states and liveliness.

``LiveSource`` reads a ``SwarmObserver`` (the launcher's own in ``swarm-sim run --view``, or one
opened by ``swarm-sim view --live``) and builds a frame on each call. ``Attachment`` is what a
viewer needs to open its own: ``swarm-sim run`` writes it as ``logs/view.json`` at start-up.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from sim_bridge.observer import SwarmObserver
from sim_bridge.view.frames import Frame, Observation, Scene, frame_from_observations, observer_time_s
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.zenoh_settings import ZenohSettings, load_zenoh_settings, write_zenoh_settings

ATTACHMENT_FILE = "view.json"  # in a swarm run's logs/
VIEWER_ZENOH_FILE = "zenoh-viewer.toml"
ATTACHMENT_SCHEMA = 1
SPEEDUP_WINDOW_S = 2.0  # wall seconds over which the speed-up is measured
TRACK_POINTS = 400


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


class LatestObserver(SwarmObserver):
    """The launcher's observer keeping only each aircraft's latest truth and state: a viewer
    attached for hours holds no history."""

    def _decode_new(self) -> None:
        super()._decode_new()
        for samples in (*self._truth.values(), *self._states.values()):
            del samples[:-1]


def open_observer(attachment: Attachment, window_s: float, max_verifications_per_peer: int) -> SwarmObserver:
    """An observer session as the attachment says, verifying states against its roster."""
    from swarm_agent.security.keys import load_roster
    from swarm_agent.security.peer_auth import PeerVerifier

    verifier = None
    if attachment.peer_roster is not None:
        try:
            roster = load_roster(attachment.peer_roster)
        except OSError as exc:
            raise AttachError("peer_roster", f"{attachment.peer_roster}: {exc} (has the run ended?)") from None
        verifier = PeerVerifier(roster, attachment.swarm_id, window_s, max_verifications_per_peer)
    settings = (ZenohSettings(mode="client", connect=(attachment.connect,)) if attachment.zenoh is None
                else load_zenoh_settings(attachment.zenoh))
    try:
        return LatestObserver(settings, attachment.swarm_id, verifier).open()
    except Exception as exc:  # zenoh's own error type: the endpoint is not there
        raise AttachError("zenoh", f"cannot open a session to {settings.connect}: {exc} (has the run ended?)") from None


def live_scene(scenario: Scenario, duration_s: float | None = None) -> Scene:
    """A scenario's scene: its radii and desired tracks over the run's duration."""
    import numpy as np

    duration = scenario.duration_s if duration_s is None else duration_s
    points = scenario.tracks().evaluate(np.linspace(0.0, duration, TRACK_POINTS))[0]  # (T, N, 2)
    g = scenario.geometry
    return Scene(name=scenario.name, source="live", ids=tuple(int(i) for i in scenario.ids), r_m=g.safe_distance_m,
                 r_alpha_m=g.r_alpha_m, R_m=g.comm_range_m, duration_s=duration,
                 tracks_m=tuple(tuple((float(x), float(y)) for x, y in points[:, k]) for k in range(len(scenario.vehicles))))


class LiveSource:
    """Frames of what ``observer`` hears now. ``epoch_unix_s`` gives swarm time's simulated t = 0
    (a callable: the launcher knows it only once started; None: the first state heard)."""

    def __init__(self, observer: SwarmObserver, scenario: Scenario, stale_after_s: float,
                 epoch_unix_s: Callable[[], float | None], duration_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.observer = observer
        self.scenario = scenario
        self.scene = live_scene(scenario, duration_s)
        self.stale_after_s = stale_after_s
        self._epoch = epoch_unix_s
        self._first_state_s: float | None = None
        self._tracks = scenario.tracks()
        self._clock = clock
        self._history: deque[tuple[float, float]] = deque()  # (wall s, simulated s)

    def _epoch_unix_s(self, observations) -> float | None:
        epoch = self._epoch()
        if epoch is not None:
            return epoch
        if self._first_state_s is None:
            times = [o.state.time_s for o in observations.values() if o.state is not None]
            self._first_state_s = min(times) if times else None
        return self._first_state_s

    def _speedup(self, t_s: float) -> float | None:
        now = self._clock()
        history = self._history
        history.append((now, t_s))
        while len(history) > 2 and now - history[0][0] > SPEEDUP_WINDOW_S:
            history.popleft()
        wall = now - history[0][0]
        return (t_s - history[0][1]) / wall if wall > 0.2 else None

    def frame(self) -> Frame | None:
        alive = self.observer.alive()
        observations = {v.id: Observation(self.observer.latest_truth(v.id), self.observer.latest_state(v.id),
                                          v.id in alive) for v in self.scenario.vehicles}
        epoch = self._epoch_unix_s(observations)
        if epoch is None:
            return None
        t = observer_time_s(observations, epoch)
        if t is None:
            return None
        desired, _ = self._tracks.evaluate(t)
        wanted = {v.id: (float(desired[k, 0]), float(desired[k, 1])) for k, v in enumerate(self.scenario.vehicles)}
        return frame_from_observations(observations, wanted, epoch, self.stale_after_s, self.scene, self._speedup(t))
