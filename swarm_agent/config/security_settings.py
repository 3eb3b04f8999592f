"""The ``[security]`` section of a scenario: how peer states are authenticated (docs/security.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from swarm_agent.config.errors import Violation, settings_from_dict

PEER_AUTH_MODES = ("ed25519", "off")


@dataclass(frozen=True)
class SecuritySettings:
    peer_auth: str = "ed25519"  # "off": states unsigned and taken from anyone (warned at start-up)
    window_s: float = 2.0  # swarm seconds a state's time may be from the receiver's now, either way
    max_verifications_per_peer: int = 4  # signatures checked per vehicle per drain of the inbox (a flood's cost)
    roster_check_period_s: float = 1.0  # wall seconds between looks at the roster file for a revocation

    @property
    def authenticated(self) -> bool:
        return self.peer_auth != "off"

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "security") -> "SecuritySettings":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "security") -> list[Violation]:
        out: list[Violation] = []
        if self.peer_auth not in PEER_AUTH_MODES:
            out.append(Violation("peer_auth", f"{where}.peer_auth: one of {PEER_AUTH_MODES}, got {self.peer_auth!r}"))
        for name in ("window_s", "roster_check_period_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                out.append(Violation("positive", f"{where}.{name}: must be a number > 0, got {value!r}"))
        n = self.max_verifications_per_peer
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            out.append(Violation("max_verifications_per_peer",
                                 f"{where}.max_verifications_per_peer: an integer >= 1, got {n!r}"))
        return out
