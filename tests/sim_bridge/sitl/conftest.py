"""Fixtures for protocol tests: the SITL as a real subprocess (see sitl_harness)."""

from __future__ import annotations

import pytest
from sitl_harness import Client, SitlProcess

from sim_bridge.sitl.launch import command


@pytest.fixture
def sitl_factory(tmp_path):
    started: list[SitlProcess] = []
    clients: list[Client] = []

    def start(*args: str, count: int = 1) -> SitlProcess:
        s = SitlProcess(command(args), tmp_path / f"sitl{len(started)}.log", count=count)
        started.append(s)
        return s

    start.clients = clients
    yield start
    for c in clients:
        c.close()
    for s in started:
        s.stop()


@pytest.fixture
def sitl(sitl_factory):
    """A SITL at speed-up 10 and a connected client; returns (process, client)."""
    proc = sitl_factory("--speedup", "10", "--sysid", "1")
    client = proc.connect()
    sitl_factory.clients.append(client)
    return proc, client
