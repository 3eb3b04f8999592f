"""MAVLink 2 signing in a swarm run (sim_bridge/swarm/mavlink_keys.py): each aircraft's SITL and
agent share a key of their own, the SITL refuses what is not signed with it, and a ground station
given the aircraft's passphrase is heard."""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from sim_bridge.swarm.agent_command import agent_command, agent_host_command  # noqa: E402
from sim_bridge.swarm.launcher import SwarmRun  # noqa: E402
from sim_bridge.swarm.mavlink_keys import SITL_KEY_STORE, generate_mavlink_keys, key_from_passphrase, key_path  # noqa: E402
from sim_bridge.swarm.options import SwarmOptions, SitlSettings  # noqa: E402
from sim_bridge.swarm.sitl_command import sitl_command  # noqa: E402
from swarm_agent.autopilots import arduplane  # noqa: E402
from swarm_agent.config.agent_settings import AgentSettings  # noqa: E402
from swarm_agent.config.scenario import load_scenario  # noqa: E402
from swarm_agent.config.signing_key import read_key_file  # noqa: E402
from tests.conftest import CONFIG, SMALL_SWARM_LEAD_S  # noqa: E402

HEADON = CONFIG / "headon2.toml"
RTL = 11  # ArduPlane's mode number
CLIENT_SYSID = 250


def test_each_aircraft_gets_a_key_of_its_own_that_only_its_owner_may_read(tmp_path):
    passphrases = generate_mavlink_keys([1, 2, 3], tmp_path / "mavlink")
    keys = {vid: read_key_file(key_path(tmp_path / "mavlink", vid)) for vid in passphrases}
    assert len(set(keys.values())) == 3 and len(set(passphrases.values())) == 3
    assert stat.S_IMODE((tmp_path / "mavlink").stat().st_mode) == 0o700
    for vid, passphrase in passphrases.items():
        assert keys[vid] == hashlib.sha256(passphrase.encode()).digest() == key_from_passphrase(passphrase)
        assert stat.S_IMODE(key_path(tmp_path / "mavlink", vid).stat().st_mode) == 0o600


def test_the_sitl_requires_the_key_in_its_store_and_the_agents_are_given_theirs(tmp_path):
    scenario = load_scenario(HEADON)
    keys = tmp_path / "mavlink"
    sitl = sitl_command(scenario, [1], AgentSettings(), SitlSettings(), speedup=1.0, epoch_unix_s=0.0,
                        observer_endpoint=None, signing_key_store=str(keys / SITL_KEY_STORE))
    assert sitl[sitl.index("--signing-key-store") + 1] == str(keys / "mavlink-{sysid}.key")
    one = agent_command("python", HEADON, 2, "tcp:x:1", tmp_path / "z.toml", 0.0, tmp_path, None, keys)
    assert one[one.index("--signing-key-file") + 1] == str(keys / "mavlink-2.key")
    host = agent_host_command("python", HEADON, {1: "tcp:x:1", 2: "tcp:x:2"}, tmp_path / "z.toml", 0.0, tmp_path,
                              None, keys)
    assert host[host.index("--mavlink-keys") + 1] == str(keys)


def test_a_run_without_signing_gives_no_key_to_anyone(tmp_path):
    scenario = load_scenario(HEADON)
    sitl = sitl_command(scenario, [1], AgentSettings(), SitlSettings(), speedup=1.0, epoch_unix_s=0.0,
                        observer_endpoint=None)
    one = agent_command("python", HEADON, 2, "tcp:x:1", tmp_path / "z.toml", 0.0, tmp_path, None)
    assert "--signing-key-store" not in sitl and "--signing-key-file" not in one


def _answers_until(conn, command: int) -> list[int]:
    """The commands answered to ``conn``'s system (COMMAND_ACK, 20 s of wall time at most), up to
    ``command``'s answer."""
    heard = []
    while not heard or heard[-1] != command:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=20.0)
        assert m is not None, f"no answer to the signed command; heard answers to {heard}"
        if m.target_system == CLIENT_SYSID:
            heard.append(m.command)
    return heard


def _final_bad_signatures(log_text: str, sysid: int) -> int:
    return int(re.search(rf"sysid {sysid}: final rx stats .*?bad_signature=(\d+)", log_text)[1])


@pytest.mark.slow
@pytest.mark.parametrize("agents_per_process", [1, 2])
def test_a_signed_swarm_run_refuses_an_unsigned_command_from_another_client_mid_run(tmp_path, agents_per_process):
    options = SwarmOptions(out_dir=tmp_path / "run", speedup=5.0, duration_s=60.0, progress=False,
                           agents_per_process=agents_per_process, lead_s=SMALL_SWARM_LEAD_S)
    with SwarmRun(HEADON, load_scenario(HEADON), options) as run:
        run.start()
        run.wait_ready()
        run.fly(until_s=10.0)
        client = mavutil.mavlink_connection(run.ground_station_url(1), source_system=CLIENT_SYSID,
                                            source_component=190)
        try:
            assert client.wait_heartbeat(timeout=10.0) is not None  # its telemetry is signed, and still readable
            client.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                         mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RTL, 0, 0, 0, 0, 0)
            client.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                         mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            # the same client, now signing with the aircraft's key: answered, after the two before it
            client.setup_signing(key_from_passphrase(run.ground_station_passphrase(1)), sign_outgoing=True)
            client.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0,
                                         1, 0, 0, 0, 0, 0, 0)
            answered = _answers_until(client, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
        finally:
            client.close()
        refused_by_s = run.sim_time_s()
        assert answered == [mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES]
        run.fly(until_s=refused_by_s + 10.0)
        assert run.commanding_since(refused_by_s)
        after = [t for t in run.observer.truth()[1] if t.sim_time_s >= refused_by_s]
        assert after and all(t.mode == arduplane.GUIDED for t in after)
        record = run.record()
    assert record.extra["mavlink_signing"] is True
    assert _final_bad_signatures((tmp_path / "run" / "logs" / "sitl-1.log").read_text(), 1) == 2
    assert _final_bad_signatures((tmp_path / "run" / "logs" / "sitl-2.log").read_text(), 2) == 0
    agents = [json.loads((tmp_path / "run" / "logs" / f"agent-{vid}.json").read_text()) for vid in (1, 2)]
    assert all(a["phase"] == "ENGAGED" and a["autopilot"]["setpoints"] > 0 for a in agents)
