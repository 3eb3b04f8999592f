"""swarm-router with credentials, as a real process on loopback: mutual TLS admits only clients
with a certificate of the swarm's authority; access control lets each vehicle publish, and hold
a liveliness token, only under its own keys; a vehicle revoked while the router runs loses its
sessions and permissions."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import pytest
import zenoh

from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config
from swarm_agent.messages import alive_key, area_state_key, state_key, truth_key
from swarm_agent.security.keys import Roster, generate_keys, load_roster
from swarm_agent.security.tls import (READERS, TRUTH_WRITER, access_control, check_router_tls, client_tls, generate_tls,
                                     vehicle_name)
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


class RouterProcess:
    """A running swarm-router and the client sessions opened to it (``client(name)``)."""

    def __init__(self, credentials, tmp_path, *extra_args: str):
        self.credentials, self.log = credentials, tmp_path / "router.log"
        self.endpoint = f"tls/127.0.0.1:{_free_port()}"
        self.proc = subprocess.Popen([sys.executable, "-m", "swarm_agent.router", "--listen", self.endpoint,
                                      "--credentials", str(credentials), "--swarm", SWARM, *extra_args], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=open(self.log, "w"), text=True)
        self.sessions: list[zenoh.Session] = []
        assert "listening" in self.proc.stdout.readline(), self.log.read_text()

    def client(self, name: str | None, extra: dict | None = None) -> zenoh.Session:
        tls = client_tls(self.credentials, name) if name else {"transport/link/tls/root_ca_certificate":
                                                               str(self.credentials / "ca.pem")}
        s = zenoh.open(build_zenoh_config(ZenohSettings(mode="client", connect=[self.endpoint],
                                                        extra_json5={**tls, **(extra or {})})))
        self.sessions.append(s)
        return s

    def close(self) -> None:
        for s in self.sessions:
            s.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:  # a router holds no state: killing it loses nothing
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def router(credentials, tmp_path):
    """The router of a roster that revokes vehicle 3: its ``client`` function."""
    running = RouterProcess(credentials, tmp_path)
    try:
        yield running.client
    finally:
        running.close()


@pytest.fixture
def open_roster(tmp_path):
    """Credentials whose roster revokes no one yet."""
    keys = tmp_path / "keys"
    generate_keys([1, 2, 3], keys)
    generate_tls(keys, [*(vehicle_name(i) for i in (1, 2, 3)), *READERS], ["127.0.0.1"])
    return keys


@pytest.fixture
def start_router(open_roster, tmp_path):
    """``start_router(*args)``: a router of ``open_roster`` with swarm-router's ``args``."""
    started: list[RouterProcess] = []

    def start(*args: str) -> RouterProcess:
        started.append(RouterProcess(open_roster, tmp_path, *args))
        return started[-1]

    try:
        yield start
    finally:
        for running in started:
            running.close()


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


class Tokens:
    """The liveliness tokens of the swarm a session sees come and go."""

    def __init__(self, session: zenoh.Session):
        self.session, self.events = session, []
        self.sub = session.liveliness().declare_subscriber(
            f"swarm/{SWARM}/alive/*", lambda s: self.events.append((str(s.key_expr), s.kind)))

    def alive(self) -> set[str]:
        """The tokens the router holds now (a liveliness query)."""
        return {str(r.ok.key_expr) for r in self.session.liveliness().get(f"swarm/{SWARM}/alive/*", timeout=10.0)
                if r.ok is not None}

    def until_alive(self, key: str) -> None:
        deadline = time.monotonic() + 10.0
        while key not in self.alive():
            assert time.monotonic() < deadline, f"{key} never alive"


def _processed(session: zenoh.Session) -> None:
    """Once the router answers a query from ``session``, it has handled all that session sent before."""
    replies = list(session.liveliness().get(f"swarm/{SWARM}/alive/*", timeout=10.0))
    assert all(r.ok is not None or r.err is not None for r in replies)


@pytest.mark.parametrize("rogue", [vehicle_name(2), "ground-station"])
def test_no_session_but_a_vehicles_own_makes_it_look_alive(router, rogue):
    tokens = Tokens(router("observer"))
    v2 = router(vehicle_name(2))
    own = v2.liveliness().declare_token(alive_key(SWARM, 2))
    tokens.until_alive(alive_key(SWARM, 2))
    other = v2 if rogue == vehicle_name(2) else router(rogue)
    forged = [other.liveliness().declare_token(alive_key(SWARM, vid)) for vid in (1, 3)]  # 1 absent, 3 revoked
    _processed(other)
    assert tokens.alive() == {alive_key(SWARM, 2)}
    assert [key for key, _ in tokens.events] == [alive_key(SWARM, 2)]
    for token in (*forged, own):
        token.undeclare()


def test_no_other_session_can_make_a_live_vehicle_look_dead(router):
    tokens = Tokens(router("observer"))
    v1 = router(vehicle_name(1))
    token = v1.liveliness().declare_token(alive_key(SWARM, 1))
    tokens.until_alive(alive_key(SWARM, 1))
    rogue = router(vehicle_name(2))
    rogue.liveliness().declare_token(alive_key(SWARM, 1)).undeclare()  # a token of its own, declared and withdrawn
    rogue.delete(alive_key(SWARM, 1))
    rogue.put(alive_key(SWARM, 1), b"")
    _processed(rogue)
    assert tokens.alive() == {alive_key(SWARM, 1)}
    assert tokens.events == [(alive_key(SWARM, 1), zenoh.SampleKind.PUT)]
    token.undeclare()


def _revoke(roster_path, vehicle_id: int) -> None:
    subprocess.run([sys.executable, "-m", "swarm_agent.security.cli", "revoke", str(roster_path), str(vehicle_id)],
                   cwd=ROOT, check=True, capture_output=True)


def _cut_off(running: RouterProcess, revoke) -> None:
    """Vehicles 1 and 2 publishing and alive, vehicle 2 revoked by ``revoke()``: its token goes,
    its states no longer reach anyone, it hears no one, and vehicle 1 is heard again."""
    observer = running.client("observer")
    tokens, inbox = Tokens(observer), Inbox(observer, f"swarm/{SWARM}/state/*")
    v1, v2 = running.client(vehicle_name(1)), running.client(vehicle_name(2))
    heard_by_2 = Inbox(v2, f"swarm/{SWARM}/state/*")
    token = v2.liveliness().declare_token(alive_key(SWARM, 2))  # held: a token dropped is withdrawn
    _heard(inbox, v2, state_key(SWARM, 2))
    _heard(heard_by_2, v1, state_key(SWARM, 1))  # vehicle 2 hears vehicle 1 before
    tokens.until_alive(alive_key(SWARM, 2))
    revoke()
    deadline = time.monotonic() + 10.0
    while (alive_key(SWARM, 2), zenoh.SampleKind.DELETE) not in tokens.events:
        assert time.monotonic() < deadline, "vehicle 2's token outlived its revocation"
        time.sleep(0.01)
    _heard(inbox, v1, state_key(SWARM, 1))  # the observer and vehicle 1 back on the new session
    heard_by_2.got.clear()
    v2.put(state_key(SWARM, 2), b"revoked", congestion_control=zenoh.CongestionControl.BLOCK)
    again = v2.liveliness().declare_token(alive_key(SWARM, 2))
    _processed(v2)
    v1.put(state_key(SWARM, 1), b"sentinel")
    assert inbox.until(state_key(SWARM, 1)) == [(state_key(SWARM, 1), b"sentinel")]
    assert tokens.alive() == set()
    assert [key for key, _ in heard_by_2.got if key != state_key(SWARM, 2)] == []  # its own puts reach its own inbox
    token.undeclare()
    again.undeclare()


def test_a_vehicle_revoked_in_the_roster_is_cut_off_by_the_running_router(start_router, open_roster):
    running = start_router()
    _cut_off(running, lambda: _revoke(open_roster / "roster.toml", 2))
    assert "revoked since: [2]" in running.log.read_text()


def test_sighup_makes_the_router_read_the_roster_at_once(start_router, open_roster):
    running = start_router("--roster-check-period", "3600")
    _cut_off(running, lambda: (_revoke(open_roster / "roster.toml", 2), running.proc.send_signal(signal.SIGHUP)))


def test_a_roster_that_does_not_load_leaves_the_access_control_in_use(start_router, open_roster):
    running = start_router()
    inbox = Inbox(running.client("observer"), f"swarm/{SWARM}/state/*")
    v2 = running.client(vehicle_name(2))
    _heard(inbox, v2, state_key(SWARM, 2))
    (open_roster / "roster.toml").write_text("revoked = [2\n")  # half written
    deadline = time.monotonic() + 10.0
    while "refused" not in running.log.read_text():
        assert time.monotonic() < deadline, "the router never looked at the broken roster"
        time.sleep(0.05)
    v2.put(state_key(SWARM, 2), b"still admitted")
    assert inbox.until(state_key(SWARM, 2)) == [(state_key(SWARM, 2), b"still admitted")]
    assert "access control for vehicles" not in running.log.read_text()


def test_the_routers_certificates_are_checked_before_a_reload_gives_up_the_session(open_roster, tmp_path):
    check_router_tls(open_roster)
    other = tmp_path / "other"
    generate_tls(other, [], ["127.0.0.1"])
    (open_roster / "router.tls.key").write_bytes((other / "router.tls.key").read_bytes())
    with pytest.raises(ValueError, match="router.tls.key is not the key of"):
        check_router_tls(open_roster)
    (open_roster / "router.pem").write_bytes((other / "router.pem").read_bytes())
    with pytest.raises(ValueError, match="not issued by"):
        check_router_tls(open_roster)
    (open_roster / "ca.pem").write_text("not a certificate")
    with pytest.raises(ValueError):
        check_router_tls(open_roster)
