"""The MAVLink session on its own (an ArduPlane's): connecting, polling while the link is down, and what it makes of messages."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.autopilots.base import AutopilotError, CommandRequest, ErrorKind
from swarm_agent.transport.mavlink_link import READ_CHUNK, AutopilotSettings, mavlink
from swarm_agent.core.frames import GeoOrigin


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_refused_connection_is_one_attempt_not_pymavlinks_retries(capfd):
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{_closed_port()}", system_id=1), GeoOrigin(47.0, 8.0))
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
        link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{port}", system_id=1, connect_timeout_s=0.2),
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


def test_polling_without_a_link_waits_its_timeout_instead_of_spinning(monkeypatch):
    link = _link()
    waits, sleep, here = [], time.sleep, threading.current_thread()

    def recorded_sleep(seconds):
        if threading.current_thread() is here:
            waits.append(seconds)
        sleep(seconds)

    monkeypatch.setattr(time, "sleep", recorded_sleep)
    for _ in range(10):
        assert link.poll(timeout_s=0.02) == []
    assert waits == [0.02] * 10  # a loop retrying the link keeps its pace



def _received(msg):
    """``msg`` as the link receives it: packed by system 1's autopilot, then decoded."""
    sender = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def _link() -> ArduPlane:
    return ArduPlane(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1), GeoOrigin(47.0, 8.0))


@given(st.floats(-1.2, 1.2), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))
def test_attitude_body_rates_give_the_euler_yaw_rate(bank_rad, pitch_rad, psi_dot_rad_s):
    # body rates of an aircraft turning at psi_dot with constant roll and pitch
    q = psi_dot_rad_s * math.sin(bank_rad) * math.cos(pitch_rad)
    r = psi_dot_rad_s * math.cos(bank_rad) * math.cos(pitch_rad)
    enc = _autopilot()
    link = _feeding(enc.attitude_encode(7050, bank_rad, pitch_rad, 0.0, 0.0, q, r), _gpi(enc, 7050))
    [telemetry] = link.poll()
    assert telemetry.turn_rate_rad_s == pytest.approx(-psi_dot_rad_s, abs=1e-5)  # float32 on the wire


def test_an_attitude_with_non_finite_angles_is_counted_and_changes_nothing():
    enc = _autopilot()
    link = _feeding(enc.attitude_encode(7000, 0.2, 0.0, 0.0, 0.0, 0.0, 0.3),
                    enc.attitude_encode(7050, math.inf, 0.0, 0.0, 0.0, 0.1, 0.3),
                    enc.attitude_encode(7050, 0.2, math.nan, 0.0, 0.0, 0.1, 0.3),
                    _gpi(enc, 7050))
    [telemetry] = link.poll()
    assert telemetry.turn_rate_rad_s == pytest.approx(-0.3 * math.cos(0.2), abs=1e-5)
    assert link.counters["bad_attitude"] == 2


def test_a_wind_of_infinite_direction_is_counted_and_the_last_wind_kept():
    enc = _autopilot()
    link = _feeding(enc.wind_encode(90.0, 5.0, 0.0), enc.wind_encode(math.inf, 5.0, 0.0),
                    enc.wind_encode(90.0, math.nan, 0.0), _gpi(enc, 7050))
    [telemetry] = link.poll()
    assert telemetry.wind_en_m_s == pytest.approx((-5.0, 0.0), abs=1e-6)
    assert link.counters["bad_wind"] == 2


def _yaw_rate_attitude(enc, time_boot_ms: int, psi_dot_rad_s: float):
    """ATTITUDE of a level, unbanked turn at psi_dot."""
    return enc.attitude_encode(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, psi_dot_rad_s)


def test_a_position_takes_the_yaw_rate_of_its_instant_when_its_attitude_comes_after_it():
    """A step's messages as the SITL writes them, position first: the ATTITUDE read before the
    position is 50 ms older (the yaw rate of the aircraft a step earlier)."""
    enc = _autopilot()
    link = _feeding(_yaw_rate_attitude(enc, 7000, 0.00), _gpi(enc, 7000),
                    _gpi(enc, 7050), _yaw_rate_attitude(enc, 7050, 0.02))
    assert [t.turn_rate_rad_s for t in link.poll()] == [0.0, pytest.approx(-0.02, abs=1e-6)]
    assert link.counters["attitude_far_from_position"] == 0


def test_positions_of_several_steps_read_in_one_poll_each_take_their_own_yaw_rate():
    """A SITL catching up writes several steps at once: each position its own step's attitude,
    not the newest one read."""
    enc = _autopilot()
    steps = [(7000 + 50 * k, 0.01 * k) for k in range(4)]
    link = _feeding(*(m for t, rate in steps for m in (_gpi(enc, t), _yaw_rate_attitude(enc, t, rate))))
    rates = [t.turn_rate_rad_s for t in link.poll()]
    assert rates == [pytest.approx(-rate, abs=1e-6) for _, rate in steps]


def test_a_flood_is_handled_a_read_at_a_time_not_held_whole():
    """A parsed message takes twenty times its bytes: each read's messages are handled before
    the next read is taken, so that a flood is never held whole."""
    enc = _autopilot()
    per_read = READ_CHUNK // len(_gpi(enc, 7000).pack(enc))
    link = _feeding(*(_gpi(enc, 7000 + k) for k in range(3 * per_read)))
    handled, at_each_read = [0], []
    handle, recv = link._handle, link.conn.recv

    def counting_handle(msg):
        handled[0] += 1
        return handle(msg)

    def noting_recv(n):
        at_each_read.append(handled[0])
        return recv(n)

    link._handle, link.conn.recv = counting_handle, noting_recv
    link.poll()
    assert at_each_read[0] == 0 and 0 < at_each_read[1] < at_each_read[2] < handled[0]


def test_between_attitudes_the_yaw_rate_is_interpolated_and_a_far_attitude_is_counted():
    """ArduPilot stamps each message when it sends it: a position between two attitudes gets the
    rate in between; one whose nearest ATTITUDE is over half a period away is counted."""
    enc = _autopilot()
    link = _feeding(_yaw_rate_attitude(enc, 7000, 0.0), _gpi(enc, 7010), _yaw_rate_attitude(enc, 7050, 0.05),
                    _gpi(enc, 7100))
    near, far = link.poll()
    assert near.turn_rate_rad_s == pytest.approx(-0.01, abs=1e-6)
    assert far.turn_rate_rad_s == pytest.approx(-0.05, abs=1e-6)
    assert link.counters["attitude_far_from_position"] == 1


def test_attitudes_from_before_a_reboot_are_forgotten():
    """Boot time going back: the older attitudes' times are of another boot."""
    enc = _autopilot()
    link = _feeding(_yaw_rate_attitude(enc, 9000, 0.3), _yaw_rate_attitude(enc, 20, 0.1), _gpi(enc, 9000))
    [telemetry] = link.poll()
    assert telemetry.turn_rate_rad_s == pytest.approx(-0.1, abs=1e-6)


def test_a_command_ack_addressed_to_another_component_is_not_taken_for_ours():
    """On a link shared with a ground station, the autopilot's answers to it pass by too."""
    link = _link()
    link.conn = _NullConnection()
    requests = link.stream_requests()
    link.send_requests(requests)
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    interval = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    link._handle(_received(enc.command_ack_encode(interval, mavlink.MAV_RESULT_DENIED, 0, 0, 255,
                                                  mavlink.MAV_COMP_ID_MISSIONPLANNER)))
    assert link.outcome(requests) == (False, []) and link.counters["acks_for_others"] == 1
    for _ in requests:
        link._handle(_received(enc.command_ack_encode(interval, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 1,
                                                      mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)))
    assert link.outcome(requests) == (True, [])


def test_requests_are_accepted_only_when_every_one_is_and_in_progress_is_no_refusal():
    link = _link()
    link.conn = _NullConnection()
    requests = link.stream_requests()  # five of one command
    link.send_requests(requests)
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    for result in (mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_ACCEPTED,
                   mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_ACCEPTED):
        link._handle(_received(enc.command_ack_encode(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, result)))
    assert link.outcome(requests) == (False, [])
    link._handle(_received(enc.command_ack_encode(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)))
    assert link.outcome(requests) == (True, [])
    link._handle(_received(enc.command_ack_encode(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_DENIED)))
    assert link.outcome(requests) == (False, ["MAV_RESULT_DENIED"])


def test_answers_to_commands_not_requested_are_not_collected():
    """Acks of commands others sent on a shared link arrive all the time: nothing may pile up."""
    link = _link()
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    for _ in range(100):
        link._handle(_received(enc.command_ack_encode(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0)))
    assert link.answers == {}


class _NullConnection:
    """A pymavlink connection that sends nowhere, for the answers' bookkeeping alone."""

    def __init__(self):
        self.mav = mavlink.MAVLink(self, 1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)

    def write(self, buf):
        pass


def _gpi(enc, time_boot_ms: int):
    return enc.global_position_int_encode(time_boot_ms, 470000000, 80000000, 100000, 100000, 1200, 0, 0, 9000)


def _position(enc, time_boot_ms: int):
    return _received(_gpi(enc, time_boot_ms))


def _autopilot():
    return mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)


class _Feed(_NullConnection):
    """A connection from which ``poll`` reads the given messages' bytes, as if all were waiting."""

    first_byte = False

    def __init__(self, messages):
        super().__init__()
        self._waiting = b"".join(bytes(m.get_msgbuf()) for m in messages)

    def recv(self, n):
        data, self._waiting = self._waiting[:n], self._waiting[n:]
        return data

    def select(self, timeout):
        if not self._waiting:
            time.sleep(min(timeout, 0.01))
        return bool(self._waiting)


def _feeding(*messages) -> ArduPlane:
    """A link with a time base (SYSTEM_TIME with UTC) that reads ``messages`` (as the autopilot
    sends them) at its next poll."""
    link = _link()
    link._handle(_received(_autopilot().system_time_encode(1_700_000_000_000_000, 5000)))
    link.conn = _Feed(map(_received, messages))
    return link


def test_positions_wait_for_the_autopilots_utc_time():
    """ArduPilot's SYSTEM_TIME has no UTC until GPS time: boot-time stamps would be judged
    against the peers' UTC ones, so there is no telemetry until then."""
    link = _link()
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    link.conn = _Feed([_position(enc, 5000), _received(enc.system_time_encode(0, 5500)),  # no GPS time yet
                       _position(enc, 6000)])
    assert link.poll() == []
    assert link.counters["no_swarm_time"] == 2
    link.conn = _Feed([_received(enc.system_time_encode(1_700_000_000_000_000, 7000)), _position(enc, 7050)])
    [telemetry] = link.poll()
    assert telemetry.swarm_time_s == pytest.approx(1_700_000_000.05)


def test_a_new_connection_forgets_the_time_base_of_the_old_one():
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{server.getsockname()[1]}", system_id=1),
                             GeoOrigin(47.0, 8.0))
        enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
        link._handle(_received(enc.system_time_encode(1_700_000_000_000_000, 7000)))
        assert link.has_swarm_time
        link.open()  # perhaps to a rebooted autopilot: its boot clock started again
        try:
            assert not link.has_swarm_time
            link._handle(_received(enc.system_time_encode(1_700_000_000_000_000, 7000)))
            link.conn.reconnect()  # pymavlink's own, after a reset or EOF: a new connection too
            assert not link.has_swarm_time
        finally:
            link.close()


def test_at_start_up_the_agent_waits_for_an_autopilot_that_is_not_listening_yet():
    from swarm_agent.daemon import open_autopilot

    port = _closed_port()
    server = socket.socket()

    def start_listening_later():
        time.sleep(1.2)  # two refused attempts first
        server.bind(("127.0.0.1", port))
        server.listen(1)

    threading.Thread(target=start_listening_later, daemon=True).start()
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{port}", system_id=1), GeoOrigin(47.0, 8.0))
    try:
        open_autopilot(link, threading.Event())
        assert link.conn is not None
    finally:
        link.close()
        server.close()


def test_a_stop_request_ends_the_start_up_wait():
    from swarm_agent.daemon import open_autopilot

    stop = threading.Event()
    stop.set()
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{_closed_port()}", system_id=1), GeoOrigin(47.0, 8.0))
    with pytest.raises(AutopilotError, match="refused"):
        open_autopilot(link, stop)


class _Autopilot:
    """The autopilot's end of a real TCP link, in pymavlink, driven step by step by the test."""

    def __init__(self):
        from pymavlink import mavutil

        self.port = _closed_port()
        self.conn = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{self.port}", source_system=1,
                                               source_component=mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.requests: list[int] = []  # message ids asked for by SET_MESSAGE_INTERVAL

    def heartbeat(self):
        self.conn.recv_msg()  # accepts the agent's connection first
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 15, 4)

    def read_requests(self, count: int, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while len(self.requests) < count and time.monotonic() < deadline:
            msg = self.conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.1)
            if msg is not None and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.requests.append(int(msg.param1))

    def read_requests_until(self, command: int, timeout_s: float = 10.0) -> bool:
        """Read the stream requests sent before a COMMAND_LONG ``command`` (a sentinel sent after them)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.1)
            if msg is not None and msg.command == command:
                return True
            if msg is not None and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.requests.append(int(msg.param1))
        return False

    def answer(self, result: int, count: int = 3):
        for _ in range(count):
            self.conn.mav.command_ack_send(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, result)


class _Clock:
    def __init__(self):
        self.now_s = 100.0

    def __call__(self):
        return self.now_s


@pytest.fixture
def reconnected():
    """An agent that has just reconnected to a live autopilot, heartbeat back, streams wanted."""
    from swarm_agent.agent import Agent
    from swarm_agent.config.agent_settings import AgentSettings
    from swarm_agent.config.scenario import load_scenario
    from tests.conftest import CONFIG

    from swarm_agent.config.zenoh_settings import ZenohSettings
    from swarm_agent.transport.peers import PeerLink

    autopilot = _Autopilot()
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{autopilot.port}", system_id=1), GeoOrigin(47.0, 8.0))
    clock = _Clock()
    peers = PeerLink(ZenohSettings(mode="peer", listen=(f"tcp/127.0.0.1:{_closed_port()}",)), "headon", 1)
    peers.open()
    agent = Agent(load_scenario(CONFIG / "sitl_headon.toml"), 1, AgentSettings(), autopilot=link, peers=peers,
                  wall_clock=clock)
    agent.reconnect()
    deadline = time.monotonic() + 10.0
    while not link.link_alive and time.monotonic() < deadline:
        autopilot.heartbeat()
        link.poll(timeout_s=0.05)
    assert link.link_alive
    yield agent, autopilot, clock
    link.close()
    autopilot.conn.close()
    peers.close()


def _answers_read(agent, count: int) -> None:
    deadline = time.monotonic() + 10.0
    answers = agent.autopilot.answers
    while len(answers.get(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [])) < count and time.monotonic() < deadline:
        agent.autopilot.poll(timeout_s=0.05)


def test_the_stream_requests_after_a_reconnection_do_not_wait_for_their_answers(reconnected):
    agent, autopilot, _ = reconnected
    agent.check_failsafes()  # a request that waited would come back only after 3 x 1.5 s, failed
    autopilot.read_requests(5)
    assert sorted(autopilot.requests) == sorted(
        [mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_ATTITUDE,
         mavlink.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
         mavlink.MAVLINK_MSG_ID_WIND]
    )
    assert agent.counters["stream_requests_failed"] == 0


def test_stream_requests_all_accepted_are_not_asked_again(reconnected):
    agent, autopilot, clock = reconnected
    agent.check_failsafes()
    autopilot.read_requests(5)
    autopilot.answer(mavlink.MAV_RESULT_ACCEPTED, count=5)
    _answers_read(agent, 5)
    for _ in range(3):
        clock.now_s += 5.0
        agent.check_failsafes()
    # the sentinel: another command on the same link, sent after any request asked again
    agent.autopilot.send_requests((CommandRequest(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                                  (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)),))
    assert autopilot.read_requests_until(mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert len(autopilot.requests) == 5 and agent.counters["stream_requests_failed"] == 0


def test_a_refused_stream_request_is_counted_and_asked_again(reconnected):
    agent, autopilot, _ = reconnected
    agent.check_failsafes()
    autopilot.read_requests(3)
    autopilot.answer(mavlink.MAV_RESULT_DENIED, count=1)
    _answers_read(agent, 1)
    agent.check_failsafes()
    autopilot.read_requests(6)
    assert len(autopilot.requests) == 6 and agent.counters["stream_requests_failed"] == 1


def test_unanswered_stream_requests_are_asked_again_after_the_command_timeout(reconnected):
    agent, autopilot, clock = reconnected
    agent.check_failsafes()
    autopilot.read_requests(3)
    clock.now_s += 0.5 * agent.autopilot.settings.command_timeout_s
    agent.check_failsafes()  # still waiting: not asked again yet
    clock.now_s += agent.autopilot.settings.command_timeout_s
    agent.check_failsafes()
    autopilot.read_requests(6)
    assert len(autopilot.requests) == 6 and agent.counters["stream_requests_failed"] == 1


def test_an_alert_reaches_the_autopilot_as_a_warning_statustext_cut_to_50_characters(reconnected):
    agent, autopilot, _ = reconnected
    agent.autopilot.send_alert("ADSB A1B2C3 too fast 412m cpa 19s" + "!" * 40)
    msg = autopilot.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=10.0)
    assert msg is not None and msg.severity == mavlink.MAV_SEVERITY_WARNING
    assert msg.get_srcComponent() == mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    assert msg.text.startswith("ADSB A1B2C3 too fast 412m cpa 19s") and len(msg.text) == 50
    assert agent.autopilot.counters["alerts_sent"] == 1


def test_the_agent_sends_its_own_heartbeat_as_a_companion_computer_once_a_second(reconnected):
    agent, autopilot, clock = reconnected
    for _ in range(3):
        agent.run_once(timeout_s=0.01)
        clock.now_s += 0.5  # at 0, 0.5 and 1 s of the agent's clock: two heartbeats
    beats = []
    deadline = time.monotonic() + 10.0
    while len(beats) < 2 and time.monotonic() < deadline:
        msg = autopilot.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
        if msg is not None:
            beats.append(msg)
    assert len(beats) == 2 and agent.autopilot.counters["heartbeats_sent"] == 2
    for msg in beats:
        assert msg.get_srcSystem() == 1 and msg.get_srcComponent() == mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
        assert (msg.type, msg.autopilot) == (mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID)
        assert msg.system_status == mavlink.MAV_STATE_STANDBY  # not commanding yet


# --- typed errors ----------------------------------------------------------------------------


class _AnsweringConnection(_Feed):
    """Answers every command with ``result`` (None: never), as the autopilot would over a link."""

    def __init__(self, result: int | None):
        super().__init__([])
        self.result = result
        self._parser = mavlink.MAVLink(None)
        self._autopilot = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)

    def write(self, buf):
        msg = self._parser.decode(bytearray(buf))
        if self.result is not None and msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            ack = self._autopilot.command_ack_encode(msg.command, self.result, 0, 0, 1,
                                                     mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
            self._waiting += bytes(ack.pack(self._autopilot))


def _answering(result: int | None, **settings) -> ArduPlane:
    link = ArduPlane(AutopilotSettings(url="tcp:127.0.0.1:9", system_id=1, **settings), GeoOrigin(47.0, 8.0, 400.0))
    link.conn = _AnsweringConnection(result)
    return link


def test_a_refused_stream_request_at_start_up_is_a_refusal_naming_the_command_and_its_parameters():
    link = _answering(mavlink.MAV_RESULT_DENIED)
    with pytest.raises(AutopilotError) as raised:
        link.request_streams()
    e = raised.value
    assert (e.kind, e.command, e.command_name, e.result) == (
        ErrorKind.REFUSED, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, "SET_MESSAGE_INTERVAL", mavlink.MAV_RESULT_DENIED)
    assert str(e) == "SET_MESSAGE_INTERVAL (33, 50000): autopilot answered MAV_RESULT_DENIED"


def test_a_refused_guided_says_the_mode_and_the_autopilots_answer():
    link = _answering(mavlink.MAV_RESULT_FAILED)
    with pytest.raises(AutopilotError) as raised:
        link.engage_guided()
    assert raised.value.kind is ErrorKind.REFUSED and raised.value.command_name == "DO_SET_MODE"
    assert str(raised.value) == "DO_SET_MODE GUIDED (1, 15): autopilot answered MAV_RESULT_FAILED"


def test_refused_speed_and_altitude_at_start_up_name_every_parameter():
    link = _answering(mavlink.MAV_RESULT_DENIED)
    with pytest.raises(AutopilotError) as raised:
        link.hold_speed_and_altitude(12.0, 100.0)
    assert raised.value.kind is ErrorKind.REFUSED and raised.value.command == mavlink.MAV_CMD_GUIDED_CHANGE_SPEED
    assert str(raised.value) == "GUIDED_CHANGE_SPEED (0, 12, 0): autopilot answered MAV_RESULT_DENIED"


def test_an_accepted_guided_is_the_mode_at_once():
    link = _answering(mavlink.MAV_RESULT_ACCEPTED)
    link.engage_guided()
    assert link.mode_name == "GUIDED"


def test_a_command_never_answered_times_out_after_its_tries():
    link = _answering(None, command_timeout_s=0.05, command_retries=2)
    with pytest.raises(AutopilotError) as raised:
        link.arm()
    e = raised.value
    assert (e.kind, e.command, e.command_name, e.result) == (
        ErrorKind.TIMED_OUT, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "COMPONENT_ARM_DISARM", None)
    assert str(e) == "COMPONENT_ARM_DISARM (1): no COMMAND_ACK after 2 tries"


def test_a_command_without_a_connection_is_no_link():
    link = _link()
    with pytest.raises(AutopilotError) as raised:
        link.request_streams()
    assert raised.value.kind is ErrorKind.NO_LINK and raised.value.command_name == "SET_MESSAGE_INTERVAL"
    with pytest.raises(AutopilotError) as raised:
        link.send_requests(link.stream_requests())
    assert raised.value.kind is ErrorKind.NO_LINK and raised.value.result is None


def test_a_refused_connection_and_a_silent_autopilot_are_no_link():
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{_closed_port()}", system_id=1), GeoOrigin(47.0, 8.0))
    with pytest.raises(AutopilotError) as raised:
        link.open()
    assert raised.value.kind is ErrorKind.NO_LINK and raised.value.command is None
    link.conn = _AnsweringConnection(None)
    with pytest.raises(AutopilotError) as raised:
        link.wait_heartbeat(0.05)
    assert raised.value.kind is ErrorKind.NO_LINK and "no heartbeat from system 1" in str(raised.value)


def test_swarm_agent_exits_4_on_an_autopilot_error(monkeypatch, capsys, tmp_path):
    from swarm_agent import cli, daemon
    from swarm_agent.exit_codes import EXIT_AUTOPILOT
    from swarm_agent.transport.peers import PeerLink
    from tests.conftest import CONFIG

    def refused(self, timeout_s):
        raise AutopilotError(ErrorKind.REFUSED, "DO_SET_MODE GUIDED (1, 15): autopilot answered MAV_RESULT_DENIED")

    monkeypatch.setattr(daemon.signal, "signal", lambda *_: None)  # the test process keeps its own handlers
    monkeypatch.setattr(PeerLink, "open", lambda self: self)
    monkeypatch.setattr(PeerLink, "close", lambda self: None)
    monkeypatch.setattr(ArduPlane, "open", lambda self: None)
    monkeypatch.setattr(ArduPlane, "wait_heartbeat", refused)
    from swarm_agent.security.keys import generate_keys

    generate_keys([1, 2], tmp_path)
    assert cli.main(["--config", str(CONFIG / "sitl_headon.toml"), "--vehicle", "1", "--peer-key",
                     str(tmp_path / "vehicle-1.key"), "--peer-roster", str(tmp_path / "roster.toml")]) == EXIT_AUTOPILOT
    assert "autopilot answered MAV_RESULT_DENIED" in capsys.readouterr().err


def test_a_parameter_never_answered_times_out_after_its_tries():
    link = _answering(None, command_timeout_s=0.05, command_retries=2)
    with pytest.raises(AutopilotError) as raised:
        link.setpoint_loss()
    assert raised.value.kind is ErrorKind.TIMED_OUT
    assert str(raised.value) == "parameter FS_GCS_ENABL: no PARAM_VALUE after 2 tries"


def test_a_ground_stations_command_for_the_agent_is_taken_whatever_system_sent_it():
    link = _link()
    gcs = mavlink.MAVLink(None, 255, mavlink.MAV_COMP_ID_MISSIONPLANNER)
    for target_component in (mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, mavlink.MAV_COMP_ID_AUTOPILOT1):
        msg = gcs.command_long_encode(1, target_component, mavlink.MAV_CMD_DO_GUIDED_MASTER, 0, 1, 191, 0, 0, 0, 0, 0)
        link._handle(mavlink.MAVLink(None).decode(bytearray(msg.pack(gcs))))
    (command,) = link.operator_commands()
    assert (command.source_system, command.intent.name) == (255, "HAND_BACK")
    assert link.counters["commands_for_others"] == 1 and link.operator_commands() == []


def _adsb_vehicle(enc, icao: int, flags: int = 0x1FF, tslc: int = 1):
    return enc.adsb_vehicle_encode(icao, 470010000, 80000000, 0, 700000, 9000, 2500, 0, b"SIM1", 1, tslc, flags, 1200)


def test_adsb_reports_are_stamped_with_the_last_positions_time_less_their_time_since_contact():
    enc = _autopilot()
    link = _feeding(_gpi(enc, 7000))
    [telemetry] = link.poll()
    link.conn = _Feed([_received(_adsb_vehicle(enc, 0xA1B2C3, tslc=2))])
    link.poll()
    [report] = link.traffic_reports()
    assert report.icao_address == 0xA1B2C3 and report.time_s == pytest.approx(telemetry.swarm_time_s - 2.0)
    assert report.position_m[1] == pytest.approx(111.2, abs=0.1)  # 0.001 degree north of the origin
    assert link.traffic_reports() == []


def test_adsb_reports_that_give_no_traffic_or_come_before_any_position_are_counted():
    enc = _autopilot()
    link = _feeding(_adsb_vehicle(enc, 0xA1B2C3))
    link.poll()
    assert link.counters["traffic_before_own_time"] == 1
    link.conn = _Feed([_received(_gpi(enc, 7000))])
    link.poll()
    link.conn = _Feed([_received(_adsb_vehicle(enc, 0x1000000)), _received(_adsb_vehicle(enc, 7, flags=0))])
    link.poll()
    assert link.traffic_reports() == []
    assert link.counters["traffic_address"] == 1 and link.counters["traffic_no_position"] == 1


def test_adsb_reports_after_a_new_connection_wait_for_its_first_position():
    """The autopilot behind it may have rebooted: the old position's time stamps nothing new."""
    enc = _autopilot()
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{server.getsockname()[1]}", system_id=1),
                         GeoOrigin(47.0, 8.0))
        link._handle(_received(enc.system_time_encode(1_700_000_000_000_000, 5000)))
        link._telemetry(*link._handle(_position(enc, 7000)))
        link.open()
        try:
            link._handle(_received(_adsb_vehicle(enc, 0xA1B2C3)))
            assert link.traffic_reports() == [] and link.counters["traffic_before_own_time"] == 1
        finally:
            link.close()
