"""Telemetry streams: which messages are sent and how often (in simulated time).

Rates follow ArduPilot: REQUEST_DATA_STREAM sets a group's rate, SET_MESSAGE_INTERVAL one
message's interval. Every default stream runs at 1 Hz. As in ArduPilot no message is sent faster
than 0.8 × the main loop rate (SCHED_LOOP_RATE, 50 Hz in ArduPlane): 40 Hz.
"""

from __future__ import annotations

from sim_bridge.sitl.transport import mavlink

LOOP_RATE_HZ = 50  # ArduPlane's SCHED_LOOP_RATE default
MAX_RATE_HZ = 0.8 * LOOP_RATE_HZ  # 40 Hz
MIN_INTERVAL_MS = 25  # 1 / MAX_RATE_HZ

DEFAULT_STREAMS = (
    mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
)

STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                                              mavlink.MAVLINK_MSG_ID_GPS_RAW_INT),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                                     mavlink.MAVLINK_MSG_ID_BATTERY_STATUS),
}
# HOME_POSITION and HEARTBEAT belong to no group: only SET_MESSAGE_INTERVAL changes them, so a
# REQUEST_DATA_STREAM(ALL, 0) does not make ground stations lose them.
ALL_GROUP_MESSAGES = tuple(m for ids in STREAM_GROUPS.values() for m in ids)


class StreamScheduler:
    """Per-message intervals in simulated seconds and when each is next due.

    A stream is phase-locked: it is due at ``(k + phase_fraction) * interval``. SITL processes
    given different phases (``phase_for_sysid`` of their first aircraft) spread their telemetry
    over the period, as separate autopilots do, instead of waking every agent of a simulated
    swarm in the same instant.
    """

    def __init__(self, phase_fraction: float = 0.0) -> None:
        if not 0.0 <= phase_fraction < 1.0:
            raise ValueError(f"phase_fraction must be in [0, 1), got {phase_fraction}")
        self.phase_fraction = phase_fraction
        self.interval_s: dict[int, float] = {m: 1.0 for m in DEFAULT_STREAMS}
        self.next_due_s: dict[int, float] = {m: 0.0 for m in DEFAULT_STREAMS}
        self._soonest_s: float | None = 0.0  # min(next_due_s), None once it may have changed

    def soonest_s(self) -> float | None:
        """When the next message is due (None: no stream is on): asked at every wake-up of a
        SITL for each of its aircraft, so kept rather than searched for."""
        if self._soonest_s is None and self.next_due_s:
            self._soonest_s = min(self.next_due_s.values())
        return self._soonest_s

    def _first_due(self, interval_s: float, now_s: float) -> float:
        phase = self.phase_fraction * interval_s
        return now_s + (phase - now_s) % interval_s

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """None stops the message; otherwise it is sent every interval_s (clamped to MAX_RATE_HZ)."""
        self._soonest_s = None
        if interval_s is None:
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
            return
        self.interval_s[msg_id] = iv = max(interval_s, 1.0 / MAX_RATE_HZ)
        self.next_due_s[msg_id] = self._first_due(iv, now_s)

    def set_default(self, msg_id: int, now_s: float) -> None:
        if msg_id in DEFAULT_STREAMS:
            self.set_interval(msg_id, 1.0, now_s)
        else:
            self.set_interval(msg_id, None, now_s)

    def set_group_rate(self, group: int, rate_hz: float, now_s: float) -> bool:
        """REQUEST_DATA_STREAM; returns False for a group this vehicle has no messages in."""
        ids = ALL_GROUP_MESSAGES if group == mavlink.MAV_DATA_STREAM_ALL else STREAM_GROUPS.get(group)
        if ids is None:
            return False
        for msg_id in ids:
            self.set_interval(msg_id, 1.0 / rate_hz if rate_hz > 0 else None, now_s)
        return True

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 when off."""
        iv = self.interval_s.get(msg_id)
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, now_s: float) -> list[int]:
        """Messages due at now_s; schedules their next sending."""
        soonest = self.soonest_s()
        if soonest is None or now_s + 1e-9 < soonest:
            return []
        self._soonest_s = None
        out = []
        for msg_id, due in self.next_due_s.items():
            if now_s + 1e-9 >= due:
                out.append(msg_id)
                iv = self.interval_s[msg_id]
                nxt = due + iv
                self.next_due_s[msg_id] = nxt if nxt > now_s else now_s + iv
        return out


def phase_for_sysid(sysid: int) -> float:
    """Golden-ratio spacing: any number of consecutive ids lands spread evenly over [0, 1)."""
    return (sysid * 0.6180339887498949) % 1.0
