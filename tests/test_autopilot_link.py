"""AutopilotLink on its own: connecting, polling while the link is down, and what it makes of messages."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.autopilot import AutopilotError, AutopilotLink, AutopilotSettings, mavlink
from swarm_agent.frames import GeoOrigin


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_refused_connection_is_one_attempt_not_pymavlinks_retries(capfd):
    link = AutopilotLink(AutopilotSettings(url=f"tcp:127.0.0.1:{_closed_port()}", system_id=1), GeoOrigin(47.0, 8.0))
    with pytest.raises(AutopilotError, match="refused"):
        link.open()
    assert "sleeping" not in capfd.readouterr().out  # pymavlink's retry loop, a second per retry
    assert link.conn is None


def test_a_connection_that_hangs_is_given_up_after_the_connect_timeout():
    """A listener that never accepts, its queue full (a frozen autopilot, or SYNs into the void):
    without a timeout the connect would block the control loop for minutes."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(0)
        port = server.getsockname()[1]
        queued = []
        for _ in range(8):
            c = socket.socket()
            c.setblocking(False)
            c.connect_ex(("127.0.0.1", port))
            queued.append(c)
        link = AutopilotLink(AutopilotSettings(url=f"tcp:127.0.0.1:{port}", system_id=1, connect_timeout_s=0.2),
                             GeoOrigin(47.0, 8.0))
        outcome = []

        def attempt():
            try:
                link.open()
                outcome.append("open")
            except AutopilotError as exc:
                outcome.append(str(exc))

        t = threading.Thread(target=attempt, daemon=True)
        t.start()
        t.join(timeout=20.0)
        for c in queued:
            c.close()
    assert outcome and "timed out" in outcome[0]


def test_polling_without_a_link_waits_its_timeout_instead_of_spinning():
    link = _link()
    started = time.monotonic()
    for _ in range(10):
        assert link.poll(timeout_s=0.02) == []
    assert time.monotonic() - started >= 10 * 0.02  # a loop retrying the link keeps its pace



def _received(msg):
    """``msg`` as the link receives it: packed by system 1's autopilot, then decoded."""
    sender = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def _link() -> AutopilotLink:
    return AutopilotLink(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), GeoOrigin(47.0, 8.0))


@given(st.floats(-1.2, 1.2), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))
def test_attitude_body_rates_give_the_euler_yaw_rate(bank_rad, pitch_rad, psi_dot_rad_s):
    # body rates of an aircraft turning at psi_dot with constant roll and pitch
    q = psi_dot_rad_s * math.sin(bank_rad) * math.cos(pitch_rad)
    r = psi_dot_rad_s * math.cos(bank_rad) * math.cos(pitch_rad)
    link = _link()
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    link._handle(_received(enc.attitude_encode(0, bank_rad, pitch_rad, 0.0, 0.0, q, r)))
    assert link._yaw_rate_rad_s == pytest.approx(psi_dot_rad_s, abs=1e-5)  # float32 on the wire


def test_an_attitude_with_non_finite_angles_is_counted_and_changes_nothing():
    link = _link()
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    link._handle(_received(enc.attitude_encode(0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.3)))
    before = link._yaw_rate_rad_s
    link._handle(_received(enc.attitude_encode(0, math.inf, 0.0, 0.0, 0.0, 0.1, 0.3)))
    link._handle(_received(enc.attitude_encode(0, 0.2, math.nan, 0.0, 0.0, 0.1, 0.3)))
    assert link._yaw_rate_rad_s == before and link.counters["bad_attitude"] == 2


def test_at_start_up_the_agent_waits_for_an_autopilot_that_is_not_listening_yet():
    from swarm_agent.cli import open_autopilot

    port = _closed_port()
    server = socket.socket()

    def start_listening_later():
        time.sleep(1.2)  # two refused attempts first
        server.bind(("127.0.0.1", port))
        server.listen(1)

    threading.Thread(target=start_listening_later, daemon=True).start()
    link = AutopilotLink(AutopilotSettings(url=f"tcp:127.0.0.1:{port}", system_id=1), GeoOrigin(47.0, 8.0))
    try:
        open_autopilot(link, threading.Event())
        assert link.conn is not None
    finally:
        link.close()
        server.close()


def test_a_stop_request_ends_the_start_up_wait():
    from swarm_agent.cli import open_autopilot

    stop = threading.Event()
    stop.set()
    link = AutopilotLink(AutopilotSettings(url=f"tcp:127.0.0.1:{_closed_port()}", system_id=1), GeoOrigin(47.0, 8.0))
    with pytest.raises(AutopilotError, match="refused"):
        open_autopilot(link, stop)


def test_streams_unanswered_after_a_reconnection_are_asked_again_and_the_agent_goes_on():
    from swarm_agent.agent import Agent
    from swarm_agent.agent_config import AgentSettings
    from swarm_agent.scenario import load_scenario
    from tests.conftest import CONFIG

    class Reconnected:
        """An autopilot link back up (heartbeats) whose first stream request goes unanswered."""

        settings = AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1)
        link_alive = True
        requests = 0

        def close(self):
            pass

        def open(self):
            pass

        def request_streams(self):
            self.requests += 1
            if self.requests == 1:
                raise AutopilotError("no COMMAND_ACK for command 511 after 3 tries")

    autopilot = Reconnected()
    agent = Agent(load_scenario(CONFIG / "sitl_headon.toml"), 1, AgentSettings(), autopilot=autopilot, peers=None)
    agent.reconnect()
    agent.check_failsafes()  # refused: counted, not raised
    assert (autopilot.requests, agent.counters["stream_requests_failed"]) == (1, 1)
    agent.check_failsafes()
    agent.check_failsafes()
    assert autopilot.requests == 2  # asked again once, then no more
