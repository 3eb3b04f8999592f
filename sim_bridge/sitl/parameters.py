"""The SITL's parameter table (ArduPlane names where ArduPlane has one), and what one aircraft has
in it: its own parameters first, then every other parameter of ArduPlane 4.6.3 (firmware_params).

Values are floats on the wire (MAVLink's C-cast encoding). A parameter is either writable
within a range, or read-only (its value comes from a getter, e.g. the receive counters).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.firmware_params import firmware_params
from sim_bridge.sitl.transport import RxStats, mavlink


@dataclass
class Param:
    name: str
    value: float
    lo: float = -math.inf
    hi: float = math.inf
    is_int: bool = False
    getter: Callable[[], float] | None = None  # read-only when set
    int_type: int = mavlink.MAV_PARAM_TYPE_INT32  # the MAV_PARAM_TYPE of an integer parameter

    @property
    def read_only(self) -> bool:
        return self.getter is not None

    @property
    def mav_type(self) -> int:
        return self.int_type if self.is_int else mavlink.MAV_PARAM_TYPE_REAL32

    def current(self) -> float:
        return float(self.getter()) if self.getter is not None else float(self.value)


class ParamTable:
    """Ordered parameters, looked up by name or index."""

    def __init__(self) -> None:
        self._params: list[Param] = []
        self._by_name: dict[str, int] = {}
        self.on_change: Callable[[str, float], None] | None = None

    def add(self, param: Param) -> None:
        if len(param.name) > 16:
            raise ValueError(f"parameter name too long: {param.name}")
        self._by_name[param.name] = len(self._params)
        self._params.append(param)

    def __len__(self) -> int:
        return len(self._params)

    def __iter__(self):
        return iter(self._params)

    def index_of(self, name: str) -> int | None:
        return self._by_name.get(name)

    def at(self, index: int) -> Param | None:
        return self._params[index] if 0 <= index < len(self._params) else None

    def get(self, name: str) -> Param | None:
        idx = self._by_name.get(name)
        return None if idx is None else self._params[idx]

    def value(self, name: str) -> float:
        return self._params[self._by_name[name]].current()

    def set(self, name: str, value: float) -> str | None:
        """Set a parameter; returns None on success or the reason it was refused."""
        param = self.get(name)
        if param is None:
            return "unknown parameter"
        if param.read_only:
            return "read-only"
        if not math.isfinite(value):
            return "not a finite number"
        if not param.lo <= value <= param.hi:
            return f"outside [{param.lo:g}, {param.hi:g}]"
        param.value = float(round(value)) if param.is_int else float(value)
        if self.on_change is not None:
            self.on_change(name, param.value)
        return None


#: ArduPlane's parameter format version (k_format_version), its parameter index 0, an INT16.
FORMAT_VERSION = 13

#: The kinematic model also flies the paper's 1.5-2 m/s vehicles: speeds down to 0.5 m/s.
MIN_AIRSPEED_M_S = 0.5

STAT_PARAMS = {  # parameter name -> RxStats field
    "STAT_RX_OK": "frames_ok", "STAT_RX_GARBAGE": "garbage_bytes", "STAT_RX_BADCRC": "bad_crc",
    "STAT_RX_BADSIG": "bad_signature", "STAT_RX_MALFORM": "malformed", "STAT_RX_TRUNC": "truncated",
    "STAT_RX_UNKNOWN": "unknown_msg", "STAT_RX_OTHERTGT": "other_target",
    "STAT_CMD_BAD": "bad_command", "STAT_CMD_UNSUP": "unsupported_command",
    "STAT_SP_BAD": "bad_setpoint", "STAT_PARAM_BAD": "bad_param",
}


TKOFF_ALT_M = 50.0  # ArduPlane's default


def vehicle_params(c: VehicleConfig, speedup: float, stats: RxStats, clock: SimClock) -> ParamTable:
    """One aircraft's table: FORMAT_VERSION first (index 0, as in ArduPlane), its settings
    (writable) and its receive counters (read-only)."""
    t = ParamTable()
    t.add(Param("FORMAT_VERSION", FORMAT_VERSION, is_int=True, getter=lambda: FORMAT_VERSION,
                int_type=mavlink.MAV_PARAM_TYPE_INT16))
    t.add(Param("SYSID_THISMAV", c.sysid, is_int=True, getter=lambda: c.sysid))
    t.add(Param("ROLL_LIMIT_DEG", c.bank_limit_deg, 5.0, 85.0))
    t.add(Param("AIRSPEED_CRUISE", c.airspeed_m_s, MIN_AIRSPEED_M_S, 100.0))
    t.add(Param("AIRSPEED_MIN", c.airspeed_min_m_s, MIN_AIRSPEED_M_S, 100.0))
    t.add(Param("AIRSPEED_MAX", c.airspeed_max_m_s, MIN_AIRSPEED_M_S, 100.0))
    t.add(Param("WP_LOITER_RAD", c.loiter_radius_m, -5000.0, 5000.0))
    t.add(Param("TKOFF_ALT", TKOFF_ALT_M, 0.0, 1000.0))
    t.add(Param("SIM_ROLL_TC", c.roll_tc_s, 0.0, 5.0))
    t.add(Param("SIM_ROLL_DELAY", c.roll_delay_s, 0.0, 2.0))
    t.add(Param("SIM_TURN_EFF", c.turn_efficiency, 0.1, 1.5))
    t.add(Param("SIM_WIND_SPD", c.wind_speed_m_s, 0.0, 50.0))
    t.add(Param("SIM_WIND_DIR", c.wind_from_deg, -360.0, 360.0))
    t.add(Param("SIM_WIND_TURB", c.wind_turbulence_m_s, 0.0, 10.0))
    t.add(Param("SIM_GUIDED_TMO", c.guided_timeout_s, 0.0, 600.0))
    t.add(Param("SIM_SPEEDUP", speedup, getter=lambda: clock.speedup))
    for name, fld in STAT_PARAMS.items():
        t.add(Param(name, 0, is_int=True, getter=lambda f=fld: getattr(stats, f)))
    t.add(Param("STAT_RX_DROPPED", 0, is_int=True, getter=stats.total_dropped))
    for name, kind, value in firmware_params():  # the rest of ArduPlane's, stored and reported
        if t.get(name) is None:
            is_int = kind != mavlink.MAV_PARAM_TYPE_REAL32
            t.add(Param(name, value, is_int=is_int, int_type=kind if is_int else mavlink.MAV_PARAM_TYPE_INT32))
    return t
