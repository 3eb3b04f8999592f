"""The live viewer over real Zenoh sessions, attached as a run's viewer is: a client of the
observer's peer session, hearing what the swarm's sessions send that peer."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest
import zenoh

from sim_bridge.sitl.truth import TruthState
from sim_bridge.swarm.attachment import Attachment, AttachError, write_attachment
from sim_bridge.swarm.observer import SwarmObserver
from sim_bridge.view.live import LiveSource, open_observer
from swarm_agent.config.scenario import load_scenario
from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import PeerState, alive_key, encode_peer_state, state_key, truth_key
from tests.conftest import CONFIG

SWARM = "viewlive"
EPOCH = 1.7e9
WAIT_S = 30.0  # a bound on waiting for what must come


def _wait(pred, what: str):
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"never: {what}")


def truth(sysid: int, t: float, east: float) -> TruthState:
    return TruthState(sysid=sysid, mode=15, armed=True, sim_time_s=t, lat_deg=0.0, lon_deg=0.0, east_m=east,
                      north_m=0.0, alt_m=100.0, heading_cw_from_north_rad=1.57, phi_ccw_from_east_rad=0.0,
                      bank_rad=0.0, airspeed_m_s=12.0, groundspeed_m_s=12.0, vel_east_m_s=12.0, vel_north_m_s=0.0,
                      yaw_rate_rad_s=0.0)


@pytest.fixture
def swarm():
    """The launcher's observer (a peer on a Unix socket), a stand-in swarm session connected to
    it, and a viewer attached to the observer as ``logs/view.json`` says."""
    sockets = Path(tempfile.mkdtemp(prefix="swarm-view-"))
    endpoint = f"unixsock-stream/{sockets / 'observer.sock'}"
    launcher = SwarmObserver(ZenohSettings(mode="peer", listen=(endpoint,)), SWARM).open()
    session = zenoh.open(build_zenoh_config(ZenohSettings(mode="peer", connect=(endpoint,))))
    viewer = open_observer(Attachment(config=str(CONFIG / "sitl_headon.toml"), overrides=(), swarm_id=SWARM,
                                      zenoh=None, connect=endpoint, peer_roster=None, epoch_unix_s=EPOCH), 2.0, 4)
    source = LiveSource(viewer, load_scenario(CONFIG / "sitl_headon.toml"), 0.5, lambda: EPOCH)
    try:
        yield session, source
    finally:
        viewer.close()
        session.close()
        launcher.close()


def _publish(session, t: float, east: float) -> None:
    session.put(truth_key(SWARM, 1), truth(1, t, east).encode())
    session.put(state_key(SWARM, 1), encode_peer_state(PeerState(
        vehicle_id=1, seq=int(t * 10), time_s=EPOCH + t, position_m=(east, 0.0), aux_position_m=(east + 5, 0.0),
        heading_rad=0.0, speed_m_s=12.0)))


def test_a_viewer_of_the_observers_session_draws_an_aircraft_at_its_truth(swarm):
    session, source = swarm
    token = session.liveliness().declare_token(alive_key(SWARM, 1))

    def drawn():  # its truth and its state come on two keys: a frame may have one before the other
        _publish(session, 3.0, 250.0)
        f = source.frame()
        return f if f and f.aircraft and f.aircraft[0].aux_x_m is not None else None

    frame = _wait(drawn, "a frame with its truth and its state")
    (a,) = frame.aircraft
    assert (a.x_m, a.aux_x_m, a.sample_t_s, frame.t_s) == (250.0, 255.0, 3.0, 3.0)
    _wait(lambda: not source.frame().aircraft[0].flags.ghost, "the token heard")
    token.undeclare()


def test_an_agent_whose_token_is_gone_is_shown_as_a_ghost(swarm):
    session, source = swarm
    token = session.liveliness().declare_token(alive_key(SWARM, 1))
    _wait(lambda: (_publish(session, 1.0, 0.0), source.frame() and not source.frame().aircraft[0].flags.ghost)[1],
          "a live aircraft")
    token.undeclare()
    _wait(lambda: source.frame().aircraft[0].flags.ghost, "the ghost")


def test_an_agent_whose_last_state_is_older_than_the_threshold_is_stale(swarm):
    session, source = swarm
    # until the viewer's subscribers are known to this session, what it puts reaches no one: put again
    _wait(lambda: (_publish(session, 1.0, 0.0), (f := source.frame()) and f.aircraft[0].aux_x_m is not None)[1],
          "a frame with its truth and its state")

    def newer_truth():  # truth moves on, the agent says nothing
        session.put(truth_key(SWARM, 1), truth(1, 2.0, 12.0).encode())
        return (f := source.frame()) and f.t_s == 2.0 and f

    frame = _wait(newer_truth, "the newer truth")
    assert frame.aircraft[0].flags.stale and frame.aircraft[0].state_age_s == pytest.approx(1.0)


def test_a_swarm_runs_attachment_reads_back_as_written(tmp_path):
    settings = ZenohSettings(mode="client", connect=("tcp/127.0.0.1:7447",))
    write_attachment(tmp_path, config=CONFIG / "sitl_headon.toml", overrides=["scenario.duration_s=5"],
                     swarm_id="headon", settings=settings, roster=tmp_path / "roster.toml", epoch_unix_s=EPOCH,
                     duration_s=5.0)
    attachment = Attachment.read(tmp_path)
    assert (attachment.swarm_id, attachment.overrides, attachment.epoch_unix_s) == ("headon", ("scenario.duration_s=5",), EPOCH)
    assert attachment.peer_roster == str(tmp_path / "roster.toml") and Path(attachment.zenoh).is_file()


def test_a_directory_without_an_attachment_is_refused_naming_it(tmp_path):
    with pytest.raises(AttachError) as err:
        Attachment.read(tmp_path)
    assert err.value.what == str(tmp_path) and "view.json" in err.value.reason
