"""The interface the agent flies through, whatever the autopilot (``arduplane.py`` is one).

The agent asks an ``Autopilot`` for what it needs in the words of its own loop: engage GUIDED
(the mode in which the autopilot takes the agent's setpoints), the streams, speed and altitude,
send this setpoint, our heartbeat with this status, poll telemetry, is the link alive. How each
is said on the wire, and which mode numbers, messages and parameters that takes, is the
autopilot module's business; nothing here imports pymavlink.
"""

from __future__ import annotations

import enum
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

from swarm_agent.core.missions import MissionItem
from swarm_agent.messages import Setpoint, Telemetry, TrafficReport


class ErrorKind(enum.Enum):
    REFUSED = "refused"  # the autopilot answered, with anything but ACCEPTED
    TIMED_OUT = "timed out"  # no answer in time
    NO_LINK = "no link"  # nothing to send through: not connected, or no autopilot heard
    BAD_SIGNATURE = "bad signature"  # the autopilot is heard, but not signed with our key


class AutopilotError(RuntimeError):
    """The autopilot refused or did not answer; the message says which command and why.

    ``command`` and ``command_name`` name the command (None when no command was sent: a
    connection, the first heartbeat), ``result`` is its MAV_RESULT when it was answered."""

    def __init__(self, kind: ErrorKind, message: str, command: int | None = None, command_name: str | None = None,
                 result: int | None = None):
        super().__init__(message)
        self.kind = kind
        self.command = command
        self.command_name = command_name
        self.result = result


@dataclass(frozen=True)
class CommandRequest:
    """One command to the autopilot: a COMMAND_LONG, or a COMMAND_INT in ``frame`` when one is given.

    ``label`` says in words what the parameters ask (e.g. the mode's name), for messages."""

    command: int
    params: tuple[float, ...]
    frame: int | None = None
    label: str = ""


@dataclass(frozen=True)
class AutopilotStatus:
    """What the autopilot's HEARTBEAT says."""

    mode_name: str  # as ground stations show it, e.g. "GUIDED"
    guided: bool  # in the mode in which it takes the agent's setpoints
    armed: bool


@dataclass(frozen=True)
class SetpointLoss:
    """What the aircraft does when the agent's setpoints stop: it flies on for ``lapse_s`` of
    autopilot time, then loiters at ``loiter_radius_m`` around its GUIDED target point (the
    ghost its peers keep clear of). ``elsewhere`` names a setting of the autopilot that would
    take it away from there instead (empty: none)."""

    lapse_s: float
    loiter_radius_m: float
    elsewhere: str = ""


@dataclass(frozen=True)
class Envelope:
    """What the autopilot lets the aircraft do, read from its parameters at start-up; ``names``
    gives each field's parameter, for the messages that refuse a start."""

    bank_limit_deg: float
    airspeed_min_m_s: float
    airspeed_max_m_s: float
    stall_prevention: bool  # the bank limit is lowered at low airspeed
    names: tuple[tuple[str, str], ...] = ()  # (field, the autopilot's parameter)

    def name(self, field: str) -> str:
        return dict(self.names).get(field, field)


@dataclass(frozen=True)
class GuidedTarget:
    """Where the autopilot says it flies to: its GUIDED target point, the centre of the loiter it
    returns to when setpoints lapse (East-North metres in the swarm frame, swarm time)."""

    swarm_time_s: float
    position_m: tuple[float, float]


class Intent(enum.Enum):
    """What an operator's command to the agent asks (docs/mavlink.md, "Operator handoff")."""

    HAND_BACK = "hand back"  # the agent may command again
    TAKE_OVER = "take over"  # someone else commands: the agent stops
    UNSUPPORTED = "unsupported"


class Answer(enum.Enum):
    ACCEPTED = "accepted"
    REJECTED = "temporarily rejected"  # not now (e.g. the aircraft is not in GUIDED)
    UNSUPPORTED = "unsupported"


@dataclass(frozen=True)
class OperatorCommand:
    """A command a ground station addressed to the agent itself (its own component)."""

    intent: Intent
    command: int  # as sent, for the answer
    source_system: int
    source_component: int


class CompanionStatus(enum.Enum):
    """The agent's own HEARTBEAT status: commanding, not commanding, in a failsafe."""

    ACTIVE = "active"
    STANDBY = "standby"
    CRITICAL = "critical"


class Autopilot(Protocol):
    """One autopilot over one link. Start-up commands block until accepted (AutopilotError
    otherwise); the loop's requests are sent without waiting and followed up by the caller."""

    counters: Counter[str]

    @property
    def url(self) -> str:
        """Where the link goes, for messages."""

    @property
    def command_timeout_s(self) -> float:
        """How long a command waits for its answer (wall seconds)."""

    @property
    def link_alive(self) -> bool:
        """A heartbeat from the autopilot within the heartbeat timeout."""

    @property
    def armed(self) -> bool:
        """As the last heartbeat said."""

    @property
    def guided_target(self) -> GuidedTarget | None:
        """The autopilot's last report of its target point (None before the first)."""

    def open(self) -> None:
        """Connect: one bounded attempt (AutopilotError of kind NO_LINK if it fails)."""

    def close(self) -> None:
        """Drop the connection, if any."""

    def wait_heartbeat(self, timeout_s: float) -> None:
        """Until the autopilot's first heartbeat (AutopilotError after ``timeout_s``)."""

    def poll(self, timeout_s: float = 0.0) -> list[Telemetry]:
        """Read what arrived, waiting up to ``timeout_s`` for it; the telemetry samples among it."""

    def request_streams(self) -> None:
        """Ask for the telemetry streams the loop needs, until accepted."""

    def engage_guided(self) -> None:
        """Select GUIDED, until accepted."""

    def arm(self) -> None:
        """Arm, until accepted."""

    def hold_speed_and_altitude(self, airspeed_m_s: float, altitude_m: float) -> None:
        """Ask for the airspeed and the altitude above the swarm origin, until accepted."""

    def setpoint_loss(self) -> SetpointLoss:
        """What the aircraft does when the setpoints stop, from the autopilot's own parameters."""

    def envelope(self) -> Envelope:
        """The bank and airspeed limits, from the autopilot's own parameters."""

    def mission(self) -> list[MissionItem]:
        """The autopilot's stored mission, downloaded, home left out (start-up; blocking)."""

    def stream_requests(self) -> tuple[CommandRequest, ...]:
        """The requests of ``request_streams``, for the loop to send without waiting."""

    def speed_and_altitude_requests(self, airspeed_m_s: float, altitude_m: float) -> tuple[CommandRequest, ...]:
        """The requests of ``hold_speed_and_altitude``, for the loop to send at every engagement."""

    def guided_target_requests(self, position_m: tuple[float, float], altitude_m: float) -> tuple[CommandRequest, ...]:
        """Move the GUIDED target point here (swarm frame; altitude above the swarm origin) without
        touching the setpoints that stream, and never changing the mode."""

    def operator_commands(self) -> list[OperatorCommand]:
        """The commands addressed to the agent read since the last call."""

    def traffic_reports(self) -> list[TrafficReport]:
        """The ADS-B traffic reports read since the last call (docs/mavlink.md "Traffic (ADS-B)");
        those that gave none are counted in ``counters`` by reason."""

    def answer(self, command: OperatorCommand, answer: Answer) -> None:
        """COMMAND_ACK to the ground station that sent ``command``, from the agent's component."""

    def send_requests(self, requests: tuple[CommandRequest, ...]) -> None:
        """Send each once, without waiting (AutopilotError of kind NO_LINK without a connection)."""

    def outcome(self, requests: tuple[CommandRequest, ...]) -> tuple[bool, list[str]]:
        """(every request accepted, the names of the refusals heard) since ``send_requests``."""

    def forget(self, requests: tuple[CommandRequest, ...]) -> None:
        """Stop collecting the answers to these requests."""

    def send_setpoint(self, setpoint: Setpoint) -> None:
        """Send one setpoint, without waiting."""

    def send_heartbeat(self, status: CompanionStatus) -> None:
        """The agent's own HEARTBEAT, as the aircraft's companion computer."""

    def send_alert(self, text: str) -> None:
        """A warning for the ground station (STATUSTEXT, severity WARNING, at most 50 characters),
        which the autopilot forwards on its other links."""
