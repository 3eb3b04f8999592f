"""What a command or protocol handler (``commands``, ``services``) may use of the vehicle it runs
on: its parts and its ways out. ``vehicle.Vehicle`` is one; the handlers name this protocol, not
the vehicle, so that neither module imports the other."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.flight import Flight
from sim_bridge.sitl.mission import Mission
from sim_bridge.sitl.parameters import ParamTable
from sim_bridge.sitl.streams import StreamScheduler
from sim_bridge.sitl.transport import StatsLog, mavlink


class HandlerContext(Protocol):
    config: VehicleConfig
    clock: SimClock
    counter: StatsLog  # drops and refusals, counted by reason
    enc: mavlink.MAVLink  # the vehicle's encoder (its system and component ids, its signing)
    streams: StreamScheduler
    params: ParamTable
    flight: Flight
    mission: Mission

    def send(self, msg) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...

    def send_message_by_id(self, msg_id: int, nav=None) -> None: ...

    def after_ack(self, fn: Callable[[], None]) -> None: ...
