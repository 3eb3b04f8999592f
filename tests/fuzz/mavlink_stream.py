"""Structured MAVLink input for the fuzz targets: messages with fields of any value of their
type, packed (valid CRC) as a chosen sender sends them, grouped into the turns of a loop."""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence

import atheris
from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAX_MESSAGES = 64
_INT_BITS = {"int8_t": (8, True), "uint8_t": (8, False), "int16_t": (16, True), "uint16_t": (16, False),
             "int32_t": (32, True), "uint32_t": (32, False), "int64_t": (64, True), "uint64_t": (64, False)}

Field = Callable[[atheris.FuzzedDataProvider], object]


def message_classes(names: Sequence[str]) -> tuple[type, ...]:
    return tuple(mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")] for name in names)


def value(fdp, kind: str):
    """Any value of a MAVLink scalar type (floats: NaN, inf and extremes included)."""
    if kind in ("float", "double"):
        return fdp.ConsumeFloat()
    if kind == "char":
        return fdp.ConsumeBytes(1)
    bits, signed = _INT_BITS[kind]
    low = -(1 << (bits - 1)) if signed else 0
    return fdp.ConsumeIntInRange(low, low + (1 << bits) - 1)


def fields(fdp, cls, overrides: Mapping[str, Field]) -> list:
    out = []
    for i, name in enumerate(cls.fieldnames):
        kind = cls.fieldtypes[i]
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if name in overrides:
            out.append(overrides[name](fdp))
        elif kind == "char" and n:
            out.append(fdp.ConsumeBytes(n))
        elif n:
            out.append([value(fdp, kind) for _ in range(n)])
        else:
            out.append(value(fdp, kind))
    return out


def pack(cls, values: list, sender: tuple[int, int], seq: int) -> bytes | None:
    """The message as ``sender`` sends it; None for values its wire type cannot carry."""
    encoder = mavlink.MAVLink(None, *sender)
    encoder.seq = seq
    try:
        return cls(*values).pack(encoder)
    except (struct.error, OverflowError):
        return None


def turns(data: bytes, classes: Sequence[type], senders: Sequence[tuple[int, int]],
          overrides: Mapping[str, Field] = {}) -> list[bytes]:
    """The bytes waiting at each turn of the loop, from a structured input."""
    fdp = atheris.FuzzedDataProvider(data)
    out, waiting = [], b""
    for seq in range(MAX_MESSAGES):
        if fdp.remaining_bytes() == 0:
            break
        cls = classes[fdp.ConsumeIntInRange(0, len(classes) - 1)]
        sender = senders[fdp.ConsumeIntInRange(0, len(senders) - 1)]
        packed = pack(cls, fields(fdp, cls, overrides), sender, seq & 0xFF)
        if packed is not None:
            waiting += packed
        if fdp.ConsumeBool():
            out.append(waiting)
            waiting = b""
    return [*out, waiting]


def message(name: str, *values, sender: tuple[int, int] = (1, 1)) -> bytes:
    """One message packed as ``sender`` sends it (for seeds)."""
    [cls] = message_classes([name])
    return cls(*values).pack(mavlink.MAVLink(None, *sender))
