"""A finished run played back: a recorded run directory, or a campaign's encounter flown now.

``ReplaySource`` keeps the playback clock (play, pause, seek, rate) and hands the server the
recorded sample at the playback time. It is used from the server's event loop only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from sim_bridge.output.recording import RunRecord
from sim_bridge.view.frames import Frame, frame_from_record, sample_index, scene_from_record

MAX_RATE = 1000.0  # simulated seconds per wall second the page may ask for


class ReplayError(ValueError):
    """A replay refused: ``what`` names the path or command, ``reason`` why."""

    def __init__(self, what: str, reason: str):
        super().__init__(f"{what}: {reason}")
        self.what, self.reason = what, reason


@dataclass(frozen=True)
class PlaybackState:
    """What the page's controls show (``type`` ``"replay"``)."""

    playing: bool
    t_s: float
    start_s: float
    end_s: float
    rate: float

    def to_json(self) -> dict:
        return {"type": "replay", "playing": self.playing, "t_s": round(self.t_s, 3), "start_s": self.start_s,
                "end_s": self.end_s, "rate": self.rate}


class ReplaySource:
    """Frames of ``record`` on a playback clock, starting paused at its first sample."""

    def __init__(self, record: RunRecord, clock: Callable[[], float] = time.monotonic, rate: float = 1.0):
        if len(record.t_s) == 0:
            raise ReplayError(record.scenario, "the record holds no samples")
        self.record = record
        self.scene = scene_from_record(record)
        self._clock = clock
        self._start_s, self._end_s = float(record.t_s[0]), float(record.t_s[-1])
        self._t_s = self._start_s  # playback time when last paused, sought or re-rated
        self._wall_s = clock()
        self._playing = False
        self._rate = self._checked_rate(rate)
        self._cached: tuple[int, Frame] | None = None

    @staticmethod
    def _checked_rate(rate) -> float:
        if not isinstance(rate, (int, float)) or isinstance(rate, bool) or not 0 < rate <= MAX_RATE:
            raise ReplayError("rate", f"a number in (0, {MAX_RATE:g}], got {rate!r}")
        return float(rate)

    def time_s(self) -> float:
        t = self._t_s + (self._clock() - self._wall_s) * self._rate if self._playing else self._t_s
        if t >= self._end_s and self._playing:  # the end pauses playback there
            self._playing, self._t_s = False, self._end_s
            return self._end_s
        return min(t, self._end_s)

    def _rebase(self, t_s: float) -> None:
        self._t_s, self._wall_s = t_s, self._clock()

    def state(self) -> PlaybackState:
        t = self.time_s()
        return PlaybackState(self._playing, t, self._start_s, self._end_s, self._rate)

    def frame(self) -> Frame:
        """The sample at the playback time; the same object while it does not change."""
        k = sample_index(self.record, self.time_s())
        if self._cached is None or self._cached[0] != k:
            self._cached = (k, frame_from_record(self.record, k, self.scene, self._rate))
        return self._cached[1]

    def control(self, message: dict) -> PlaybackState:
        """``{"command": "play" | "pause" | "seek" (with "t_s") | "rate" (with "rate")}``."""
        command = message.get("command") if isinstance(message, dict) else None
        t = self.time_s()
        if command == "play":
            self._rebase(self._start_s if t >= self._end_s else t)
            self._playing = True
        elif command == "pause":
            self._rebase(t)
            self._playing = False
        elif command == "seek":
            target = message.get("t_s")
            if not isinstance(target, (int, float)) or isinstance(target, bool) or target != target:
                raise ReplayError("seek", f"t_s must be a number, got {target!r}")
            self._rebase(min(max(float(target), self._start_s), self._end_s))
        elif command == "rate":
            rate = self._checked_rate(message.get("rate"))
            self._rebase(t)
            self._rate = rate
            self._cached = None
        else:
            raise ReplayError("command", f"one of play, pause, seek, rate, got {command!r}")
        return self.state()


def load_replay(path: str | Path, encounter: str | None = None) -> RunRecord:
    """The record to replay at ``path``: a run directory (``metrics.json``, ``timeseries.csv``),
    a scenario TOML (a campaign's saved encounter, flown now by the batch simulator), or a
    campaign directory with ``encounter`` naming one of ``encounters/*.toml``."""
    from sim_bridge.batch.simulate import simulate
    from sim_bridge.output.run_files import load_run
    from sim_bridge.radio import RadioParams
    from swarm_agent.config.scenario import load_scenario

    path = Path(path)
    if path.is_dir() and encounter is not None:
        saved = sorted(p.stem for p in (path / "encounters").glob("*.toml"))
        if encounter not in saved:
            raise ReplayError(str(path), f"no encounter {encounter!r} (saved: {', '.join(saved) or 'none'})")
        path = path / "encounters" / f"{encounter}.toml"
    if path.is_file() and path.suffix == ".toml":
        scenario = load_scenario(path)
        return simulate(scenario, radio=RadioParams.from_dict(dict(scenario.sections.get("radio", {})))).record
    if (path / "metrics.json").is_file() and (path / "timeseries.csv").is_file():
        return load_run(path)[0]
    if (path / "encounters").is_dir():
        saved = sorted(p.stem for p in (path / "encounters").glob("*.toml"))
        raise ReplayError(str(path), f"a campaign: name one of its encounters with --encounter ({', '.join(saved)})")
    raise ReplayError(str(path), "neither a run directory (metrics.json, timeseries.csv), a scenario TOML, "
                                 "nor a campaign directory (encounters/)")
