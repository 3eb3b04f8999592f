"""The ``[agent]`` section of a scenario: how the daemon flies one aircraft of it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from swarm_agent.config.errors import Violation, settings_from_dict
from swarm_agent.messages import valid_swarm_id

ENGAGE_MODES = ("switch", "wait")


@dataclass(frozen=True)
class AgentSettings:
    swarm_id: str = "swarm"
    control_rate_hz: float = 20.0  # autopilot telemetry is requested at this rate; one tick per sample
    engage: str = "switch"  # "switch": the agent selects GUIDED; "wait": an operator does
    arm: bool = False
    altitude_m: float = 100.0  # held above the swarm origin with GUIDED_CHANGE_ALTITUDE
    bank_limit_deg: float = 45.0  # the autopilot's ROLL_LIMIT_DEG: omega-bar must be reachable
    turn_efficiency: float = 1.0  # the airframe's turn rate at a bank over g*tan(bank)/V (core/frames.py)
    heartbeat_timeout_s: float = 3.0  # wall seconds without a heartbeat: link lost
    telemetry_timeout_s: float = 0.5  # wall seconds without a position: stop commanding
    peer_stale_after_s: float = 0.5  # swarm seconds without a peer state: ghost (neighbours.py)
    reposition_period_s: float = 1.0  # swarm seconds between moves of the GUIDED target under the aircraft
    publish_rate_hz: float = 20.0
    mission_start_s: float | None = None  # swarm time of the trajectories' t = 0 (None: first engaged tick)
    signing_key_file: str | None = None  # this aircraft's MAVLink 2 signing key (config/signing_key.py)
    realtime_priority: int = 0  # 1-99: the control loop's thread runs SCHED_FIFO at this priority (0: normal)
    peer_area_cell_m: float = 0.0  # > 0: peer states keyed by area cells of this side (peers.py); 0: one key each
    turn_response_s: float = 0.58  # roll dead time + lag of ArduPlane 4.6.3's plane model: what [margins] allows for

    _HEADING_RETIRED: ClassVar[str] = (
        "the turn is asked for as a bank (SET_ATTITUDE_TARGET) only: ArduPlane's GUIDED_CHANGE_HEADING "
        "never lapses and latches until another mode is entered, so an aircraft whose agent stops "
        "would fly that heading without end (docs/mavlink.md, \"Heading holds\")")
    RETIRED: ClassVar[Mapping[str, str]] = {
        "setpoint_mode": _HEADING_RETIRED, "heading_lookahead_s": _HEADING_RETIRED,
        "signing_key_hex": "a secret written into the scenario that every aircraft shares; give each aircraft "
                           "its key in a file of its own: signing_key_file or --signing-key-file (docs/mavlink.md, "
                           "\"Signing\")"}

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "agent") -> "AgentSettings":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "agent") -> list[Violation]:
        out: list[Violation] = []

        def positive(name):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                out.append(Violation("positive", f"{where}.{name}: must be a number > 0, got {value!r}"))

        for name in ("control_rate_hz", "heartbeat_timeout_s", "telemetry_timeout_s",
                     "peer_stale_after_s", "reposition_period_s", "publish_rate_hz", "bank_limit_deg", "altitude_m", "turn_efficiency"):
            positive(name)
        response = self.turn_response_s
        if isinstance(response, bool) or not isinstance(response, (int, float)) or not (math.isfinite(response) and response >= 0):
            out.append(Violation("non_negative", f"{where}.turn_response_s: must be a number >= 0, got {response!r}"))
        if self.engage not in ENGAGE_MODES:
            out.append(Violation("engage", f"{where}.engage: one of {ENGAGE_MODES}, got {self.engage!r}"))
        if not isinstance(self.arm, bool):
            out.append(Violation("type", f"{where}.arm: true or false, got {self.arm!r}"))
        if not valid_swarm_id(self.swarm_id):
            out.append(Violation("swarm_id", f"{where}.swarm_id: one key chunk of letters, digits, '_', '.', '-', "
                                             f"got {self.swarm_id!r}"))
        if isinstance(self.bank_limit_deg, (int, float)) and not self.bank_limit_deg < 90:
            out.append(Violation("bank_limit", f"{where}.bank_limit_deg: must be below 90, got {self.bank_limit_deg!r}"))
        start = self.mission_start_s
        if start is not None and (isinstance(start, bool) or not isinstance(start, (int, float))
                                  or not math.isfinite(start)):
            out.append(Violation("mission_start", f"{where}.mission_start_s / --mission-start: a finite swarm "
                                                  f"time in seconds, got {start!r}"))
        cell = self.peer_area_cell_m
        if isinstance(cell, bool) or not isinstance(cell, (int, float)) or not (cell == 0 or 0 < cell < math.inf):
            out.append(Violation("peer_area_cell", f"{where}.peer_area_cell_m: 0 (off) or a finite side in metres > 0, "
                                                   f"got {cell!r}"))
        rt = self.realtime_priority
        if isinstance(rt, bool) or not isinstance(rt, int) or not 0 <= rt <= 99:
            out.append(Violation("realtime_priority", f"{where}.realtime_priority: an integer 0 (off) to 99, got {rt!r}"))
        key_file = self.signing_key_file
        if key_file is not None and not (isinstance(key_file, str) and key_file):
            out.append(Violation("signing_key_file", f"{where}.signing_key_file: the path of a key file, "
                                                     f"got {key_file!r}"))
        return out
