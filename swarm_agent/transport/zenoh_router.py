"""The Zenoh router of a swarm on several hosts (``swarm-router``, ``swarm_agent/router.py``): its
session configuration, plain or with mutual TLS and access control (docs/security.md, "The
router"), and the line it prints once it listens, which the launchers wait for."""

from __future__ import annotations

import json
from pathlib import Path

READY_LINE = "swarm-router listening"  # printed once it listens: what a launcher waits for


def router_config(listen: list[str], credentials: Path | None = None, swarm_id: str | None = None,
                  connect: list[str] = ()):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/delay", "0")
    if credentials is not None:
        from swarm_agent.security.keys import load_roster
        from swarm_agent.security.tls import access_control, router_tls

        for key, value in router_tls(credentials).items():
            conf.insert_json5(key, json.dumps(value))
        roster = load_roster(credentials / "roster.toml")
        conf.insert_json5("access_control", json.dumps(access_control(swarm_id, set(roster.public_keys) - roster.revoked)))
    return conf
