"""ArduPlane: what the agent relies on, defined once (docs/mavlink.md, "ArduPlane").

Mode numbers are ArduPlane's ``custom_mode`` values, named as ground stations show them
(pymavlink's ``mode_mapping_apm``, which MAVProxy uses).
"""

from __future__ import annotations

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

MODE_NAMES: dict[int, str] = dict(mavutil.mode_mapping_apm)  # custom_mode -> name
MODE_NUMBERS: dict[str, int] = {name: number for number, name in MODE_NAMES.items()}  # name -> custom_mode
GUIDED = MODE_NUMBERS["GUIDED"]

# SET_ATTITUDE_TARGET: ignore attitude, throttle, body pitch and yaw rate -> ArduPlane takes the roll.
ATTITUDE_TYPE_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
)


def mode_name(custom_mode: int) -> str:
    """The mode's name, or ``MODE<n>`` for a number ArduPlane does not define."""
    return MODE_NAMES.get(custom_mode, f"MODE{custom_mode}")
