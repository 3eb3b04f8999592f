"""The SITL main loop: physics at a fixed simulated rate, socket I/O, truth publishing.

Several vehicles can share one process and one clock; each has its own endpoint.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence

from sim_bridge.sitl import streams, transport
from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.truth import TRUTH_RATE_HZ, TruthState
from sim_bridge.sitl.vehicle import Vehicle

log = logging.getLogger("sitl")

_MAX_STEPS_PER_ITERATION = 20  # keeps sockets served while catching up
_HOUSEKEEPING_PERIOD = 50


class SitlRunner:
    def __init__(self, configs: Sequence[VehicleConfig], clock: SimClock,
                 truth_sink: Callable[[TruthState], None] | None = None, truth_rate_hz: float = TRUTH_RATE_HZ,
                 stream_phase: float | None = None) -> None:
        self.clock = clock
        # one scheduler for the process, as one autopilot's: its aircraft send at one phase
        # (``stream_phase``, or its first aircraft's), so that the agents flying them, sharing a
        # process, wake together and step as one batch; processes keep their phases apart
        phase = stream_phase if stream_phase is not None else (
            streams.phase_for_sysid(configs[0].sysid) if configs else 0.0)
        self.vehicles = [Vehicle(c, clock, clock.speedup, stream_phase=phase) for c in configs]
        self.truth_sink = truth_sink
        self.truth_period_steps = max(1, round(1.0 / (truth_rate_hz * clock.dt_s))) if truth_rate_hz > 0 else 0
        self.stop_event = threading.Event()
        self._behind_warned = False

    def run(self) -> None:
        endpoints = [v.endpoint for v in self.vehicles]
        by_endpoint = {id(v.endpoint): v for v in self.vehicles}
        iteration = 0
        try:
            while not self.stop_event.is_set():
                due = self.clock.steps_due()
                for _ in range(min(due, _MAX_STEPS_PER_ITERATION)):
                    self._step()
                if due > 10 * _MAX_STEPS_PER_ITERATION and not self._behind_warned:
                    self._behind_warned = True
                    log.warning("simulation is %.2f s behind its clock (speed-up too high for this machine?)",
                                due * self.clock.dt_s)
                timeout = 0.0 if due > _MAX_STEPS_PER_ITERATION else min(self._wall_s_until_next_output(), 0.05)
                received = transport.poll(endpoints, timeout)
                if received:  # physics up to now first: a command acts from its arrival on
                    for _ in range(min(self.clock.steps_due(), _MAX_STEPS_PER_ITERATION)):
                        self._step()
                for ep, peer, msg in received:
                    by_endpoint[id(ep)].handle(msg, peer)
                iteration += 1
                if iteration % _HOUSEKEEPING_PERIOD == 0:
                    for ep in endpoints:
                        ep.housekeeping()
        finally:
            self.close()

    def _wall_s_until_next_output(self) -> float:
        """Wall seconds until a step that sends something (telemetry or truth) is due.

        Steps in between are run in a batch when that one is due, or when a message arrives
        (so that it acts at its arrival time): the physics is the same, the process wakes
        at the telemetry rate instead of the physics rate.
        """
        clock = self.clock
        soonest_s = min((due_s for v in self.vehicles if (due_s := v.next_output_s()) is not None), default=None)
        step = math.inf if soonest_s is None else max(clock.steps, math.ceil(soonest_s / clock.dt_s - 1e-6))
        if self.truth_sink is not None and self.truth_period_steps:
            # truth goes out after the step that brings the count to a multiple of the period
            step = min(step, (clock.steps // self.truth_period_steps + 1) * self.truth_period_steps - 1)
        return 0.05 if step == math.inf else clock.wall_s_until_step(int(step))

    def _step(self) -> None:
        for v in self.vehicles:
            v.advance()
        for v in self.vehicles:  # then every aircraft's telemetry, back to back: their agents wake together
            v.send_due()
        self.clock.advance()
        if self.truth_sink is not None and self.truth_period_steps and self.clock.steps % self.truth_period_steps == 0:
            for v in self.vehicles:
                self.truth_sink(v.truth())

    def close(self) -> None:
        for v in self.vehicles:
            v.endpoint.close()
            if v.tlog is not None:
                v.tlog.close()
            log.info("sysid %d: final rx stats %s", v.sysid, v.stats.summary())
