"""Several hosts: agents as Zenoh clients of a router, each in its own network namespace.

Two namespaces, each joined to the root namespace by a veth pair; ``swarm-router`` listens in the
root namespace on both veth addresses; one peer-state publisher per namespace connects to it as
a client. Needs root and ``ip netns`` (skipped with the reason otherwise).
"""

import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.swarm_agent.transport.peer_echo import report_of

PORT = 7447
HOSTS = {"a": ("10.231.1.1", "10.231.1.2"), "b": ("10.231.2.1", "10.231.2.2")}  # (root side, namespace side)


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@pytest.fixture
def namespaces():
    if shutil.which("ip") is None:
        pytest.skip("no 'ip' command (iproute2) on this machine")
    tag = f"swt{os.getpid() % 100000}"
    made: list[str] = []
    try:
        for name, (root_ip, ns_ip) in HOSTS.items():
            ns = f"{tag}{name}"
            try:
                _ip("netns", "add", ns)
            except (subprocess.CalledProcessError, PermissionError) as exc:
                pytest.skip(f"network namespaces not permitted here: {getattr(exc, 'stderr', exc)}")
            made.append(ns)
            _ip("link", "add", f"{ns}h", "type", "veth", "peer", "name", f"{ns}n")
            _ip("link", "set", f"{ns}n", "netns", ns)
            _ip("addr", "add", f"{root_ip}/24", "dev", f"{ns}h")
            _ip("link", "set", f"{ns}h", "up")
            _ip("netns", "exec", ns, "ip", "addr", "add", f"{ns_ip}/24", "dev", f"{ns}n")
            _ip("netns", "exec", ns, "ip", "link", "set", f"{ns}n", "up")
            _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        yield {name: f"{tag}{name}" for name in HOSTS}
    finally:
        for ns in made:
            subprocess.run(["ip", "link", "del", f"{ns}h"], capture_output=True)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def test_agents_on_two_hosts_exchange_states_through_a_router(namespaces):
    router = subprocess.Popen(
        [sys.executable, "-m", "swarm_agent.router",
         "--listen", f"tcp/{HOSTS['a'][0]}:{PORT}", "--listen", f"tcp/{HOSTS['b'][0]}:{PORT}"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert "listening" in router.stdout.readline()
        procs = {}
        for me, peer, host in ((1, 2, "a"), (2, 1, "b")):
            procs[me] = subprocess.Popen(
                ["ip", "netns", "exec", namespaces[host], sys.executable, str(ROOT / "tests" / "swarm_agent" / "transport" / "peer_echo.py"),
                 "--mode", "client", "--connect", f"tcp/{HOSTS[host][0]}:{PORT}", "--swarm", "multihost",
                 "--id", str(me), "--peer", str(peer), "--count", "20", "--timeout", "20"],
                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )
        for me, proc in procs.items():
            out, err = proc.communicate(timeout=60)
            assert proc.returncode == 0, err[-2000:]
            heard = report_of(out)["heard"]
            assert heard, f"vehicle {me} heard nothing from its peer on the other host"
    finally:
        router.terminate()
        router.wait(timeout=10)
