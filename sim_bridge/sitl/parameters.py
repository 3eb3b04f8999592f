"""The SITL's parameter table (ArduPlane names where ArduPlane has one).

Values are floats on the wire (MAVLink's C-cast encoding). A parameter is either writable
within a range, or read-only (its value comes from a getter, e.g. the receive counters).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_bridge.sitl.transport import mavlink


@dataclass
class Param:
    name: str
    value: float
    lo: float = -math.inf
    hi: float = math.inf
    is_int: bool = False
    getter: Callable[[], float] | None = None  # read-only when set

    @property
    def read_only(self) -> bool:
        return self.getter is not None

    @property
    def mav_type(self) -> int:
        return mavlink.MAV_PARAM_TYPE_INT32 if self.is_int else mavlink.MAV_PARAM_TYPE_REAL32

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
