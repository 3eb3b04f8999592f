"""A mission planned in a ground station reaches the agent: MAVProxy's ``wp load`` of a
Mission Planner file uploads it to the autopilot (the real ArduPlane 4.6.3 SITL and ours), and
the agent's own link downloads the same waypoints (AutopilotLink.download_mission, ArduPlane.mission);
an autopilot that does not answer, or refuses, is a typed error."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest

from swarm_agent.autopilots.arduplane import ArduPlane
from swarm_agent.autopilots.base import AutopilotError, ErrorKind
from swarm_agent.config.missions import read_mission
from swarm_agent.core.frames import CMAC
from swarm_agent.core.missions import track_from_items
from swarm_agent.transport.mavlink_link import AutopilotSettings, mavlink
from tests.swarm_agent.config.test_missions import MISSIONS

pytest.importorskip("MAVProxy")

from tests.mission_upload import AUTOPILOTS, loaded  # noqa: E402

SQUARE = MISSIONS / "square.waypoints"  # home at CMAC, four waypoints 300 m about it


@pytest.fixture
def uploaded(request, tmp_path):
    """The square loaded by MAVProxy's ``wp load`` into that autopilot: the agent's link URL."""
    with loaded(request.param, SQUARE, CMAC, tmp_path) as url:
        yield url


@pytest.mark.slow
@pytest.mark.parametrize("uploaded", AUTOPILOTS, indirect=True)
def test_a_mission_loaded_by_mavproxy_downloads_to_the_agent_as_its_waypoints(uploaded):
    link = ArduPlane(AutopilotSettings(url=uploaded, system_id=1), CMAC)
    try:
        link.open()
        link.wait_heartbeat(30.0)
        downloaded = link.mission()
    finally:
        link.close()
    planned = read_mission(SQUARE)
    assert [(i.seq, i.command, i.frame) for i in downloaded] == [(i.seq, i.command, i.frame) for i in planned]
    for got, want in zip(downloaded, planned):
        assert (got.lat_deg, got.lon_deg, got.alt_m) == pytest.approx((want.lat_deg, want.lon_deg, want.alt_m),
                                                                      abs=1e-7)
    flown = np.array(track_from_items(downloaded, CMAC, 10.0, True, "autopilot").terms[0].waypoints_m)
    assert flown == pytest.approx(np.array(track_from_items(planned, CMAC, 10.0, True, "file").terms[0].waypoints_m),
                                  abs=0.02)


class ScriptedAutopilot:
    """An autopilot of system 1 over a real TCP socket (pymavlink at both ends) that answers each
    message the link sends with ``answer(message)``'s messages."""

    def __init__(self, answer):
        from pymavlink import mavutil

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self._listen = lambda: mavutil.mavlink_connection(f"tcpin:127.0.0.1:{self.port}", source_system=1,
                                                          source_component=mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.answer = answer
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        self._ready.wait(5.0)

    def _run(self):
        conn = self._listen()
        self._ready.set()
        try:
            while not self._stop.is_set():
                msg = conn.recv_match(blocking=True, timeout=0.05)
                if msg is None or msg.get_type() == "BAD_DATA":
                    continue
                for reply in self.answer(msg):
                    conn.mav.send(reply)
        finally:
            conn.close()

    def close(self):
        self._stop.set()
        self._thread.join(5.0)


def _download_from(answer, **settings):
    autopilot = ScriptedAutopilot(answer)
    link = ArduPlane(AutopilotSettings(url=f"tcp:127.0.0.1:{autopilot.port}", system_id=1, command_timeout_s=0.2,
                                       command_retries=2, **settings), CMAC)
    try:
        link.open()
        return link, link.download_mission()
    finally:
        link.close()
        autopilot.close()


def _ack(result):
    return mavlink.MAVLink_mission_ack_message(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, result, 0)


def test_a_mission_list_never_answered_times_out_after_its_tries():
    with pytest.raises(AutopilotError) as raised:
        _download_from(lambda msg: [])
    assert raised.value.kind is ErrorKind.TIMED_OUT
    assert str(raised.value) == "mission download: no MISSION_COUNT after 2 tries"


def test_a_mission_item_refused_by_the_autopilot_is_a_refusal_naming_it():
    def answer(msg):
        if msg.get_type() == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, 3, 0)]
        return [_ack(mavlink.MAV_MISSION_ERROR)] if msg.get_type() == "MISSION_REQUEST_INT" else []

    with pytest.raises(AutopilotError) as raised:
        _download_from(answer)
    assert raised.value.kind is ErrorKind.REFUSED
    assert str(raised.value) == "mission item 0 of 3: autopilot answered MAV_MISSION_ERROR"


def test_a_mission_count_for_a_ground_station_on_the_link_is_not_taken_for_ours():
    def answer(msg):
        if msg.get_type() != "MISSION_REQUEST_LIST":
            return []
        return [mavlink.MAVLink_mission_count_message(255, mavlink.MAV_COMP_ID_MISSIONPLANNER, 7, 0),
                mavlink.MAVLink_mission_count_message(1, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, 0, 0)]

    link, items = _download_from(answer)
    assert items == [] and link.counters["mission_for_others"] == 1
