"""Fuzz target: what the autopilot sends, as bytes on the link, through the agent.

The bytes go through pymavlink's parser (as ``mavutil`` reads a connection) into an
``ArduPlane`` link, whose telemetry, time base, guided target and operator commands drive an
``Agent`` (the real controller; fakes only for the clock and the peers). Inputs are raw bytes
(first byte even) or a structured message stream (odd): messages the agent handles and others,
their fields any value of their type (NaN, inf and extremes included), each packed as the
autopilot, a ground station or a stranger would send it, with the loop turning between them.

Contract: nothing but dropping and counting; every telemetry sample, setpoint and shared state
finite; nothing raised.
"""

from __future__ import annotations

import math

from pymavlink import mavutil

from swarm_agent.agent import Agent
from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.scenario import load_scenario
from swarm_agent.messages import PeerStateError, decode_peer_state, encode_peer_state
from swarm_agent.transport.mavlink_link import AutopilotSettings, mavlink
from tests.conftest import CONFIG
from tests.fuzz import mavlink_stream as stream

SCENARIO = load_scenario(CONFIG / "sitl_headon.toml")
SETTINGS = AgentSettings.from_dict(SCENARIO.sections["agent"])
SYSID = 1
TICK_S = 0.05
# the messages the agent reads, and a few it does not
HANDLED = ("HEARTBEAT", "SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT", "WIND", "POSITION_TARGET_GLOBAL_INT",
           "COMMAND_ACK", "COMMAND_LONG", "PARAM_VALUE")
OTHERS = ("COMMAND_INT", "SET_ATTITUDE_TARGET", "STATUSTEXT", "GPS_RAW_INT", "VFR_HUD")
MESSAGES = stream.message_classes(HANDLED + OTHERS)
SENDERS = ((SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1), (255, 190), (SYSID, 190), (2, 1))


class Bytes(mavutil.mavfile):
    """A connection that reads what was written into it and swallows what is sent."""

    def __init__(self) -> None:
        super().__init__(None, "fuzz", source_system=SYSID, source_component=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.waiting = b""

    def recv(self, n=None):
        n = len(self.waiting) if n is None else n
        out, self.waiting = self.waiting[:n], self.waiting[n:]
        return out

    def write(self, buf):
        return len(buf)


class Clock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


class Peers:
    """No peers; what the agent shares must encode (peers may still drop it, as "range")."""

    def poll(self, now_s=None):
        return []

    def out_of_window(self):
        return []

    def events(self):
        return []

    def publish(self, state) -> None:
        try:
            decode_peer_state(encode_peer_state(state))
        except PeerStateError as exc:
            assert exc.reason == "range", exc

    def stats(self) -> dict:
        return {}


class Flight:
    """A fresh link and agent for one input."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.link = ArduPlane(AutopilotSettings(url="fuzz", system_id=SYSID), SCENARIO.origin)
        self.link.conn = Bytes()
        self.agent = Agent(SCENARIO, 1, SETTINGS, self.link, Peers(), wall_clock=self.clock)
        sent = self.link.send_setpoint

        def send_setpoint(setpoint):
            assert all(map(math.isfinite, (setpoint.turn_rate_rad_s, setpoint.bank_rad))), setpoint
            sent(setpoint)

        self.link.send_setpoint = send_setpoint
        poll = self.link.poll

        def poll_checked(timeout_s=0.0):
            samples = poll(timeout_s)
            for t in samples:
                assert all(map(math.isfinite, (t.swarm_time_s, *t.position_m, t.course_ccw_from_east_rad,
                                               t.turn_rate_rad_s, t.ground_speed_m_s, *t.wind_en_m_s))), t
            return samples

        self.link.poll = poll_checked

    def turn(self, data: bytes) -> None:
        self.link.conn.waiting += data
        self.clock.now_s += TICK_S
        self.agent.run_once(timeout_s=0.0)


def check(data: bytes) -> None:
    if not data:
        return
    flight = Flight()
    for chunk in stream.turns(data[1:], MESSAGES, SENDERS) if data[0] & 1 else [data[1:]]:
        flight.turn(chunk)


def seeds() -> list[bytes]:
    """Raw streams of an ArduPlane in GUIDED flying east: heartbeats, time, attitude, positions,
    wind, its guided target, acks and a ground station's DO_GUIDED_MASTER."""
    heartbeat = stream.message("HEARTBEAT", mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                               mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15, 4, 3)
    lat, lon = round(SCENARIO.origin.lat_deg * 1e7), round(SCENARIO.origin.lon_deg * 1e7)
    frames = [heartbeat]
    for i in range(8):
        ms = 5000 + 50 * i
        frames += [
            stream.message("SYSTEM_TIME", 1_700_000_000_000_000 + ms * 1000, ms),
            stream.message("ATTITUDE", ms, 0.1, 0.02, 1.5, 0.0, 0.01, 0.05),
            stream.message("GLOBAL_POSITION_INT", ms, lat, lon - 2000 + 20 * i, 100000, 100000, 0, 1200, 0, 9000),
        ]
    extra = [
        stream.message("WIND", 270.0, 3.0, 0.0),
        stream.message("POSITION_TARGET_GLOBAL_INT", 5400, mavlink.MAV_FRAME_GLOBAL, 0, lat, lon, 100.0,
                       0, 0, 0, 0, 0, 0, 0, 0),
        stream.message("COMMAND_ACK", mavlink.MAV_CMD_DO_REPOSITION, 0, 0, 0, SYSID,
                       mavlink.MAV_COMP_ID_ONBOARD_COMPUTER),
        stream.message("PARAM_VALUE", b"WP_LOITER_RAD", 80.0, mavlink.MAV_PARAM_TYPE_REAL32, 1000, 5),
        stream.message("COMMAND_LONG", SYSID, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, mavlink.MAV_CMD_DO_GUIDED_MASTER,
                       0, 255, 190, 0, 0, 0, 0, 0, sender=(255, 190)),
    ]
    whole = b"".join(frames)
    return [b"\x00" + whole, b"\x00" + whole + b"".join(extra), b"\x00" + whole[:len(whole) // 2] + b"\xfd\x09",
            *(b"\x00" + m for m in extra)]
