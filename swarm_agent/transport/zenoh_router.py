"""The Zenoh router of a swarm on several hosts (``swarm-router``, ``swarm_agent/router.py``): its
session configuration, plain or with mutual TLS and access control (docs/security.md, "The
router"), the revocations it takes while it runs, and the line it prints once it listens, which
the launchers wait for.

Zenoh compiles a router's access control once, when its session opens. So that a vehicle
revoked in the roster loses its sessions and permissions without a restart of the process,
``SwarmRouter`` watches the roster and, when the vehicles it admits change (or on ``reload()``,
swarm-router's SIGHUP, which also re-reads the certificates), closes its session and opens
another on the same endpoints under the new access control. Every client is dropped with the
old session and reconnects to the new one on its own; the revoked vehicle's certificate then
admits it to nothing, its liveliness token is gone with its old session and it may declare no
other.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from swarm_agent.config.errors import ConfigError

READY_LINE = "swarm-router listening"  # printed once it listens: what a launcher waits for
ROSTER_CHECK_PERIOD_S = 0.2  # wall seconds between looks at the roster: a revocation is taken within this

log = logging.getLogger("swarm_agent.router")


def router_config(listen: list[str], credentials: Path | None = None, swarm_id: str | None = None,
                  connect: list[str] = (), admitted: frozenset[int] | None = None):
    """The router's Zenoh configuration. With ``credentials``: mutual TLS, and access control
    for the vehicles ``admitted`` (default: the roster's, less those it revokes)."""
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
        if admitted is None:
            admitted = admitted_vehicles(load_roster(credentials / "roster.toml"))
        conf.insert_json5("access_control", json.dumps(access_control(swarm_id, admitted)))
    return conf


def admitted_vehicles(roster) -> frozenset[int]:
    """The vehicles the router lets publish: the roster's, less those it revokes."""
    return frozenset(roster.public_keys) - roster.revoked


class SwarmRouter:
    """The router's one session (``open``, ``close``), and with credentials its access control kept
    to the roster: ``poll()`` from the process's loop takes a changed roster within
    ``check_period_s``; ``reload()`` re-reads roster and certificates now. A roster that does not
    load leaves the access control in use (``RosterFile``). ``reopened`` counts the sessions
    replaced; ``admitted`` is the vehicles the current one lets publish."""

    def __init__(self, listen: list[str], credentials: Path | None = None, swarm_id: str | None = None,
                 connect: list[str] = (), check_period_s: float = ROSTER_CHECK_PERIOD_S):
        from swarm_agent.security.keys import RosterFile

        self.listen, self.credentials, self.swarm_id, self.connect = list(listen), credentials, swarm_id, list(connect)
        self.roster = RosterFile(credentials / "roster.toml", check_period_s) if credentials is not None else None
        self.admitted = admitted_vehicles(self.roster.current()) if self.roster is not None else None
        self.session = None
        self.reopened = 0

    def _config(self):
        return router_config(self.listen, self.credentials, self.swarm_id, self.connect, self.admitted)

    def open(self) -> "SwarmRouter":
        import zenoh

        self.session = zenoh.open(self._config())
        return self

    def poll(self) -> bool:
        """Take a changed roster: the session reopened if the admitted vehicles changed."""
        if self.roster is None:
            return False
        return self._admit(admitted_vehicles(self.roster.current()), "roster changed")

    def reload(self) -> bool:
        """Re-read the roster and the certificates now: the session reopened whatever changed
        (a certificate file may have), unless the roster or the certificates are refused."""
        if self.roster is None:
            return False
        return self._admit(admitted_vehicles(self.roster.current(force=True)), "reload asked", always=True)

    def _admit(self, admitted: frozenset[int], why: str, always: bool = False) -> bool:
        if admitted == self.admitted and not always:
            return False
        from swarm_agent.security.tls import check_router_tls

        previous = self.admitted
        try:
            check_router_tls(self.credentials)  # before the session in use is given up
        except (ConfigError, OSError, ValueError) as exc:
            log.error("%s, but the router's certificates are refused; the access control in use stays: %s", why, exc)
            return False
        import zenoh

        started = time.monotonic()
        self.session.close()
        self.admitted = admitted
        try:
            self.session = zenoh.open(self._config())
        except zenoh.ZError as exc:  # what Zenoh alone refuses: the session in use comes back
            log.error("%s, but Zenoh refused the new session (%s); the access control in use stays", why, exc)
            self.admitted = previous
            self.session = zenoh.open(self._config())
            return False
        self.reopened += 1
        log.warning("%s: access control for vehicles %s (revoked since: %s, admitted since: %s); every session "
                    "dropped and re-admitted under it in %.0f ms", why, sorted(admitted), sorted(previous - admitted),
                    sorted(admitted - previous), 1e3 * (time.monotonic() - started))
        return True

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


__all__ = ["READY_LINE", "ROSTER_CHECK_PERIOD_S", "SwarmRouter", "admitted_vehicles", "router_config"]
