"""The stored mission and its upload, as ArduPlane 4.6.3 keeps and takes them (measured on the
firmware, docs/mavlink.md "Missions").

* Item 0 is home: a download always serves the vehicle's home there (MAV_FRAME_GLOBAL, metres
  above mean sea level), and the item 0 of an upload is taken and discarded.
* MISSION_COUNT n > 0 truncates the stored mission to n items at once, then asks for items 0 to
  n - 1 in order with MISSION_REQUEST; each item received is written in place as it comes. The
  last one is answered MISSION_ACK ACCEPTED (and "Flight plan received"). MISSION_COUNT 0 and
  MISSION_CLEAR_ALL clear the mission (home stays) and are answered ACCEPTED.
* An item of another sequence number than the one asked for is answered INVALID_SEQUENCE and the
  upload goes on. An item the firmware refuses ends it (``refusal``): a command the dialect does
  not know UNSUPPORTED, a frame that is not global UNSUPPORTED_FRAME, a non-finite p1-p4 or
  altitude INVALID_PARAM1-4 or INVALID_PARAM7, a latitude or longitude out of range
  INVALID_PARAM5_X or INVALID_PARAM6_Y (the firmware's SITL build aborts on a MISSION_ITEM whose
  latitude is NaN, a floating-point exception: ours refuses it as out of range). A new
  MISSION_COUNT starts another upload.
* The item asked for is asked again every ``REQUEST_REPEAT_S``; ``UPLOAD_TIMEOUT_S`` after the
  last item (or the count) the upload ends with OPERATION_CANCELLED, the items written so far
  kept. Both on simulated time, as the firmware's.
* A count over ``CAPACITY`` is NO_SPACE ("Only 655 items are supported").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.sitl.transport import mavlink

REQUEST_REPEAT_S = 1.0
UPLOAD_TIMEOUT_S = 8.0
CAPACITY = 655  # the firmware's SITL build: a larger MISSION_COUNT is refused
_KNOWN_COMMANDS = frozenset(mavlink.enums["MAV_CMD"])
# MAV_FRAME_GLOBAL, MISSION, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT(_INT)
_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})
_INVALID_PARAMS = (mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_INVALID_PARAM2,
                   mavlink.MAV_MISSION_INVALID_PARAM3, mavlink.MAV_MISSION_INVALID_PARAM4)


def refusal(msg) -> int | None:
    """The MAV_MISSION_RESULT the firmware refuses a MISSION_ITEM(_INT) with (measured), or None."""
    if msg.command not in _KNOWN_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if msg.frame not in _FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    for value, result in zip((msg.param1, msg.param2, msg.param3, msg.param4), _INVALID_PARAMS):
        if not math.isfinite(value):
            return result
    if not math.isfinite(msg.z):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    scale = 1.0 if msg.get_type() == "MISSION_ITEM" else 1e-7
    if not -90.0 <= msg.x * scale <= 90.0:  # NaN too
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if not -180.0 <= msg.y * scale <= 180.0:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    return None


@dataclass(frozen=True)
class StoredItem:
    """One stored item as MISSION_ITEM_INT carries it (x, y in 1e-7 degrees)."""

    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @classmethod
    def of(cls, msg) -> "StoredItem":
        """From a MISSION_ITEM_INT, or a MISSION_ITEM (degrees, rounded to 1e-7)."""
        if msg.get_type() == "MISSION_ITEM":
            x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
        else:
            x, y = msg.x, msg.y
        return cls(msg.frame, msg.command, msg.autocontinue, (msg.param1, msg.param2, msg.param3, msg.param4),
                   x, y, msg.z)


@dataclass
class _Upload:
    system: int
    component: int
    count: int
    next_seq: int
    last_heard_s: float
    last_request_s: float


class Mission:
    """Home plus the stored items 1..n, and the upload under way, if any."""

    def __init__(self) -> None:
        self.items: list[StoredItem] = []  # items 1.. (home is the vehicle's)
        self.home_written = False  # an upload wrote item 0: counted, though served as home
        self.upload: _Upload | None = None

    @property
    def count(self) -> int:
        """What MISSION_COUNT says: home and the items; 0 for a mission never written or cleared."""
        return len(self.items) + 1 if (self.items or self.home_written) else 0

    def clear(self) -> None:
        self.items.clear()
        self.home_written = False
        self.upload = None

    def begin_upload(self, system: int, component: int, count: int, now_s: float) -> int | None:
        """MISSION_COUNT ``count`` > 0: the MAV_MISSION_RESULT to answer now (NO_SPACE), or None
        when item 0 is to be asked for."""
        if count > CAPACITY:
            return mavlink.MAV_MISSION_NO_SPACE
        del self.items[max(count - 1, 0):]
        self.upload = _Upload(system, component, count, 0, now_s, now_s)
        return None

    def take(self, msg, now_s: float) -> int | None:
        """A MISSION_ITEM(_INT) of the upload: the MAV_MISSION_RESULT to answer (INVALID_SEQUENCE, a
        ``refusal``, or ACCEPTED for the last), or None when the next one is to be asked for."""
        up, seq = self.upload, msg.seq
        if seq != up.next_seq:
            return mavlink.MAV_MISSION_INVALID_SEQUENCE
        refused = refusal(msg)
        if refused is not None:
            self.upload = None
            return refused
        item = StoredItem.of(msg)
        if seq == 0:
            self.home_written = True
        elif seq - 1 < len(self.items):
            self.items[seq - 1] = item
        else:
            self.items.append(item)
        up.next_seq, up.last_heard_s, up.last_request_s = seq + 1, now_s, now_s
        if up.next_seq == up.count:
            self.upload = None
            return mavlink.MAV_MISSION_ACCEPTED
        return None

    def due(self, now_s: float) -> str | None:
        """What the upload needs now: "cancel" (timed out), "request" (ask again) or None."""
        up = self.upload
        if up is None:
            return None
        if now_s - up.last_heard_s >= UPLOAD_TIMEOUT_S:
            self.upload = None
            return "cancel"
        if now_s - up.last_request_s >= REQUEST_REPEAT_S:
            up.last_request_s = now_s
            return "request"
        return None
