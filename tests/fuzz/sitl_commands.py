"""Fuzz target: what a ground station or an agent sends our SITL, through its vehicle.

Bytes go through the SITL's own framer into ``Vehicle``'s dispatch (commands, mode, setpoints,
stream requests, signing, the parameter, mission, file and time services), the aircraft
stepping between them. Inputs: the first byte picks the starting aircraft (GUIDED in flight,
MANUAL, on the ground), then raw bytes (second byte even) or a structured stream (odd) of the
messages it handles (PARAM_REQUEST_LIST only in the seeds: its 1400-odd answers would take most
of the run), their fields any value of their type and commands, targets and parameter names
mostly ones it knows.

Contract: every command addressed to it is answered by one COMMAND_ACK; no handler raises (the
vehicle's own catch-all, which keeps a running SITL up, is bypassed here); the aircraft's state
and what it reports stay finite.
"""

from __future__ import annotations

import math
from dataclasses import fields
from unittest import mock

from sim_bridge.sitl import commands, vehicle
from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.transport import Framer, make_decoder, mavlink
from sim_bridge.sitl.parameters import vehicle_params
from swarm_agent.autopilots import arduplane
from tests.fuzz import mavlink_stream as stream

SYSID = 1
STEPS_PER_TURN = 2  # 20 ms of flight between two turns' messages
STEPS_AFTER = 10  # and 100 ms after the last
_GUIDED = arduplane.MODE_NUMBERS["GUIDED"]
START = (
    VehicleConfig(sysid=SYSID, endpoint="udpout:127.0.0.1:9", initial_mode=_GUIDED, armed=True),
    VehicleConfig(sysid=SYSID, endpoint="udpout:127.0.0.1:9"),
    VehicleConfig(sysid=SYSID, endpoint="udpout:127.0.0.1:9", ground_start=True),
)
MESSAGES = stream.message_classes((
    "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "REQUEST_DATA_STREAM", "SET_ATTITUDE_TARGET", "SETUP_SIGNING",
    "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_REQUEST_LIST", "MISSION_COUNT",
    "MISSION_CLEAR_ALL", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM", "MISSION_ITEM_INT", "TIMESYNC",
    "FILE_TRANSFER_PROTOCOL", "HEARTBEAT"))
SENDERS = ((255, 190), (SYSID, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER), (3, 1))
COMMANDS = tuple(commands.HANDLERS)
PARAM_NAMES = ("SIM_GUIDED_TMO", "AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG",
               "WP_LOITER_RAD", "SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_TURB", "TKOFF_ALT", "STAT_RX_OK")
SPECIAL_FLOATS = (0.0, 1.0, -1.0, -2.0, 0.5, 15.0, 100.0, 360.0, 1e7, math.nan, math.inf, -math.inf)


def _one_of(choices, otherwise):
    """Mostly one of ``choices``; sometimes any value (``otherwise``)."""
    def pick(fdp):
        i = fdp.ConsumeIntInRange(0, len(choices))
        return choices[i] if i < len(choices) else otherwise(fdp)
    return pick


def _number(fdp) -> float:
    """A command parameter: a special value, a small integer, or any float."""
    kind = fdp.ConsumeIntInRange(0, 2)
    if kind == 0:
        return SPECIAL_FLOATS[fdp.ConsumeIntInRange(0, len(SPECIAL_FLOATS) - 1)]
    if kind == 1:
        return float(fdp.ConsumeIntInRange(-3, 300))
    return fdp.ConsumeFloat()


_LAT_E7, _LON_E7 = round(START[0].home.lat_deg * 1e7), round(START[0].home.lon_deg * 1e7)
OVERRIDES = {
    "command": _one_of(COMMANDS, lambda fdp: fdp.ConsumeIntInRange(0, 65535)),
    "target_system": _one_of((SYSID, 0), lambda fdp: fdp.ConsumeIntInRange(0, 255)),
    "target_component": _one_of((1, 0), lambda fdp: fdp.ConsumeIntInRange(0, 255)),
    "param_id": _one_of(tuple(n.encode() for n in PARAM_NAMES), lambda fdp: fdp.ConsumeBytes(16)),
    "custom_mode": _one_of(tuple(arduplane.MODE_NAMES), lambda fdp: fdp.ConsumeIntInRange(0, 2**32 - 1)),
    "x": _one_of((_LAT_E7,), lambda fdp: fdp.ConsumeIntInRange(-2**31, 2**31 - 1)),
    "y": _one_of((_LON_E7,), lambda fdp: fdp.ConsumeIntInRange(-2**31, 2**31 - 1)),
    "param_value": _number,
    **{f"param{i}": _number for i in range(1, 8)},
}


class _Tables:
    """One parameter table per starting aircraft, its values put back before each input:
    building ArduPlane's 1400-odd parameters would cost 4 ms an input. (Its read-only counters
    read the first vehicle's.)"""

    def __init__(self) -> None:
        self._tables = {}

    def __call__(self, config, speedup, stats, clock):
        if config not in self._tables:
            table = vehicle_params(config, speedup, stats, clock)
            self._tables[config] = table, [p.value for p in table]
        table, defaults = self._tables[config]
        for p, value in zip(table, defaults):
            p.value = value
        return table


_TABLES = _Tables()


class Sitl:
    """A fresh vehicle, its framer and what it sends, for one input."""

    def __init__(self, config: VehicleConfig) -> None:
        self.clock = SimClock()
        with mock.patch.object(vehicle, "vehicle_params", _TABLES):  # here only: other tests build their own
            self.vehicle = vehicle.Vehicle(config, self.clock)
        self.vehicle.endpoint.close()
        self.sent = mavlink.MAVLink(None, 0, 0)  # parses what the vehicle sends
        self.vehicle.endpoint.send = self._sent
        self.framer = Framer(make_decoder(None), self.vehicle.counter)
        self.acks: list[int] | None = None  # collected while a message is handled

    def _sent(self, data: bytes, only=None) -> None:
        if self.acks is None:
            return
        for msg in self.sent.parse_buffer(data) or ():
            if msg.get_type() == "COMMAND_ACK":
                self.acks.append(msg.command)

    def turn(self, data: bytes) -> None:
        for msg in self.framer.feed(data):
            command = msg.get_type() in ("COMMAND_LONG", "COMMAND_INT") and _addressed(msg)
            self.acks = [] if command else None
            self.vehicle._handle(msg, None)
            acks, self.acks = self.acks, None
            if command:
                assert acks == [msg.command], (msg, acks)
        self.fly(STEPS_PER_TURN)

    def fly(self, steps: int) -> None:
        for _ in range(steps):
            self.vehicle.step()
            self.clock.advance()
        for what in (self.vehicle.state, self.vehicle.truth()):
            assert all(math.isfinite(v) for v in _floats(what)), what


def _floats(record):
    return (v for v in (getattr(record, f.name) for f in fields(record)) if isinstance(v, float))


def _addressed(msg) -> bool:
    return msg.target_system in (0, SYSID) and msg.target_component in (0, 1)


def check(data: bytes) -> None:
    if len(data) < 2:
        return
    sitl = Sitl(START[data[0] % len(START)])
    try:
        body = data[2:]
        for chunk in stream.turns(body, MESSAGES, SENDERS, OVERRIDES) if data[1] & 1 else [body]:
            sitl.turn(chunk)
        sitl.fly(STEPS_AFTER)
    finally:
        sitl.vehicle.endpoint.close()


def _command_long(command: int, *params: float) -> bytes:
    return stream.message("COMMAND_LONG", SYSID, 1, command, 0, *params, *[0.0] * (7 - len(params)),
                          sender=(255, 190))


def seeds() -> list[bytes]:
    """Raw streams in GUIDED: mode, roll setpoints, speed, altitude, reposition, streams, a
    parameter set, a guided go-to; the parameter list alone."""
    lat, lon = START[0].home.lat_deg, START[0].home.lon_deg
    gcs = (255, 190)
    messages = [
        _command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, _GUIDED),
        stream.message("SET_ATTITUDE_TARGET", 0, SYSID, 1, arduplane.ATTITUDE_TYPE_MASK,
                       [math.cos(0.2), math.sin(0.2), 0.0, 0.0], 0, 0, 0, 0, sender=(SYSID, 191)),
        _command_long(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 18.0),
        stream.message("COMMAND_INT", SYSID, 1, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                       0, 0, 0, 0, 0, 0, 0, 0, 150.0, sender=gcs),
        stream.message("COMMAND_INT", SYSID, 1, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_DO_REPOSITION, 0, 0,
                       -1, 0, 0, 0, round(lat * 1e7) + 3000, round(lon * 1e7), 120.0, sender=gcs),
        _command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50000),
        _command_long(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 90.0, 2.0),
        stream.message("PARAM_SET", SYSID, 1, b"SIM_GUIDED_TMO", 2.0, mavlink.MAV_PARAM_TYPE_REAL32, sender=gcs),
        stream.message("MISSION_ITEM_INT", SYSID, 1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                       mavlink.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7) + 3000,
                       100.0, 0, sender=gcs),
        stream.message("REQUEST_DATA_STREAM", SYSID, 1, mavlink.MAV_DATA_STREAM_ALL, 10, 1, sender=gcs),
        _command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
    ]
    out = [b"\x00\x00" + b"".join(messages), b"\x01\x00" + b"".join(messages[::-1]),
           b"\x02\x00" + _command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
           b"\x00\x00" + stream.message("PARAM_REQUEST_LIST", SYSID, 1, sender=gcs)]
    out += [b"\x00\x00" + m for m in messages]
    return out
