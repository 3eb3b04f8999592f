"""swarm-router with credentials, as a real process on loopback: mutual TLS admits only clients
with a certificate of the swarm's authority, and access control lets each vehicle publish only
under its own keys."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import pytest
import zenoh

from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import alive_key, area_state_key, state_key, truth_key
from swarm_agent.security.keys import Roster, generate_keys, load_roster
from swarm_agent.security.tls import READERS, TRUTH_WRITER, access_control, client_tls, generate_tls, vehicle_name
from tests.conftest import ROOT

SWARM = "acl"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def credentials(tmp_path):
    keys = tmp_path / "keys"
    generate_keys([1, 2, 3], keys)
    generate_tls(keys, [*(vehicle_name(i) for i in (1, 2, 3, 4)), *READERS, TRUTH_WRITER], ["127.0.0.1"])
    roster = load_roster(keys / "roster.toml")
    (keys / "roster.toml").write_text(Roster(roster.public_keys, frozenset({3})).to_toml())  # 3 is revoked
    return keys


@pytest.fixture
def router(credentials, tmp_path):
    endpoint = f"tls/127.0.0.1:{_free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "swarm_agent.router", "--listen", endpoint, "--credentials",
                             str(credentials), "--swarm", SWARM], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=open(tmp_path / "router.log", "w"), text=True)
    sessions: list[zenoh.Session] = []
    try:
        assert "listening" in proc.stdout.readline(), (tmp_path / "router.log").read_text()

        def client(name: str | None, extra: dict | None = None) -> zenoh.Session:
            tls = client_tls(credentials, name) if name else {"transport/link/tls/root_ca_certificate":
                                                                str(credentials / "ca.pem")}
            s = zenoh.open(build_zenoh_config(ZenohSettings(mode="client", connect=[endpoint],
                                                            extra_json5={**tls, **(extra or {})})))
            sessions.append(s)
            return s

        yield client
    finally:
        for s in sessions:
            s.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:  # a router holds no state: killing it loses nothing
            proc.kill()
            proc.wait(10)


class Inbox:
    def __init__(self, session: zenoh.Session, key_expr: str):
        self.got: list[tuple[str, bytes]] = []
        self.sub = session.declare_subscriber(key_expr, lambda s: self.got.append((str(s.key_expr), s.payload.to_bytes())))

    def until(self, key: str, timeout_s: float = 5.0) -> list[tuple[str, bytes]]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not any(k == key for k, _ in self.got):
            time.sleep(0.01)
        return list(self.got)


def _heard(inbox: Inbox, session: zenoh.Session, key: str) -> None:
    """Put on ``key`` until the inbox hears it (declarations reach the router asynchronously)."""
    deadline = time.monotonic() + 10.0
    while not inbox.until(key, 0.1):
        assert time.monotonic() < deadline, f"{key} never arrived"
        session.put(key, b"warm-up")
    inbox.got.clear()


def test_a_vehicle_publishes_under_its_own_keys_and_no_other(router):
    inbox = Inbox(router(vehicle_name(1)), f"swarm/{SWARM}/**")
    v2 = router(vehicle_name(2))
    _heard(inbox, v2, state_key(SWARM, 2))
    for key in (state_key(SWARM, 1), state_key(SWARM, 4), area_state_key(SWARM, (0, 0), 1), alive_key(SWARM, 1),
                truth_key(SWARM, 2), "swarm/other/state/2"):
        v2.put(key, b"not mine")
    v2.put(area_state_key(SWARM, (3, -1), 2), b"mine, in a cell")
    v2.put(state_key(SWARM, 2), b"mine")
    got = inbox.until(state_key(SWARM, 2))
    assert got == [(area_state_key(SWARM, (3, -1), 2), b"mine, in a cell"), (state_key(SWARM, 2), b"mine")]


def test_a_client_without_a_certificate_is_refused(router):
    with pytest.raises(zenoh.ZError):
        router(None)


def test_a_certificate_of_another_authority_is_refused(router, tmp_path):
    other = tmp_path / "other"
    generate_tls(other, [vehicle_name(1)], ["127.0.0.1"])
    with pytest.raises(zenoh.ZError):
        router(None, {"transport/link/tls/connect_certificate": str(other / "vehicle-1.pem"),
                      "transport/link/tls/connect_private_key": str(other / "vehicle-1.tls.key"),
                      "transport/link/tls/enable_mtls": True})


@pytest.mark.parametrize("name", [vehicle_name(3), vehicle_name(4), "observer"])
def test_revoked_unknown_and_reading_clients_publish_nothing(router, name):
    inbox = Inbox(router(vehicle_name(1)), f"swarm/{SWARM}/**")
    v2 = router(vehicle_name(2))
    _heard(inbox, v2, state_key(SWARM, 2))
    other = router(name)
    for vid in (1, 2, 3, 4):
        other.put(state_key(SWARM, vid), b"forged", congestion_control=zenoh.CongestionControl.BLOCK)
    # a query after them on the same connection, answered (refused or not) by the router: once
    # its final reply is back, the router has passed on or dropped the forgeries before it
    replies = list(other.get(state_key(SWARM, 1), timeout=10.0))
    assert all(r.ok is not None for r in replies), "the router never answered the query"
    v2.put(state_key(SWARM, 2), b"sentinel")  # so anything it passed on is in the inbox first
    assert inbox.until(state_key(SWARM, 2)) == [(state_key(SWARM, 2), b"sentinel")]


def test_an_observer_reads_every_state_of_the_swarm(router):
    inbox = Inbox(router("observer"), f"swarm/{SWARM}/state/**")
    v2 = router(vehicle_name(2))
    _heard(inbox, v2, state_key(SWARM, 2))
    v2.put(state_key(SWARM, 2), b"seen")
    assert inbox.until(state_key(SWARM, 2)) == [(state_key(SWARM, 2), b"seen")]


def test_the_access_control_table_denies_by_default_and_names_each_vehicle():
    table = access_control("s", [2, 1])
    assert table["default_permission"] == "deny" and table["enabled"]
    assert [s["id"] for s in table["subjects"] if s["id"].startswith("vehicle-")] == ["vehicle-1", "vehicle-2"]
    own = {r["id"]: r["key_exprs"] for r in table["rules"]}["own-2"]
    assert own == ["swarm/s/state/2", "swarm/s/state/*/2", "swarm/s/alive/2"]
    json.dumps(table)  # what the router is given
