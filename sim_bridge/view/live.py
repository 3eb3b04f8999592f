"""A running swarm as the viewer sees it: the observer's latest truth, states and liveliness.

``LiveSource`` reads a ``SwarmObserver`` (the launcher's own in ``swarm-sim run --view``, or one
opened by ``swarm-sim view --live`` from the run's ``sim_bridge.swarm.attachment.Attachment``)
and builds a frame on each call.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Callable

from sim_bridge.swarm.attachment import Attachment, AttachError
from sim_bridge.swarm.observer import SwarmObserver
from sim_bridge.view.frames import Frame, Observation, Scene, frame_from_observations, observer_time_s
from swarm_agent.config.scenario import Scenario
from swarm_agent.config.zenoh_settings import ZenohSettings, load_zenoh_settings

SPEEDUP_WINDOW_S = 2.0  # wall seconds over which the speed-up is measured
TRACK_POINTS = 400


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
        # only the latest of each aircraft: a viewer attached for hours holds no history
        return SwarmObserver(settings, attachment.swarm_id, verifier, history=False).open()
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
