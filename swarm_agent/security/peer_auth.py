"""Signing our peer states and admitting others' (docs/security.md).

``PeerSigner`` appends an Ed25519 signature to the 60-byte state (``messages``: the signed
form). ``PeerVerifier`` decides which received, decoded states may reach the neighbour table,
cheapest test first, so that a flood of junk costs little more than decoding it:

1. the vehicle must be in the roster and not revoked (``unknown_key``, ``revoked``);
2. its time must lie within ``window_s`` of the receiver's now, on the swarm time base
   (``out_of_window``): an old state recorded and sent again later is refused whatever its seq;
3. its (time, seq) must be after the last state admitted from that vehicle (``replayed``): a
   restarted agent counts its seq from 1 again, but its time has moved on;
4. the signature must verify (``bad_signature``: forged, tampered, or signed with another key).

A state refused by the window alone is still checked, a vehicle's newest per drain, and kept
for ``out_of_window`` when it is genuine: when every peer's is, our own clock is off
(``core.clock_watch``).

Signatures are checked for at most ``max_verifications_per_peer`` states per vehicle in one
drain (a control tick). When more arrive, the newest are tried first and only the first good
one is taken: the older are dropped as ``superseded``, those left untried as ``verify_budget``. A forger who floods under a vehicle's
id can therefore cost a receiver a bounded time per tick, never more, and at worst hide that
vehicle's genuine states, which then makes it a ghost (the silent-peer failsafe), never puts a
forged state in the table.

Agents sharing a process (simulation: ``swarm-sim run --agents-per-process K``) each receive a
peer's state through their own subscription and judge it with their own verifier, but may share
a ``CheckedSignatures``: the outcome of the signature check itself, a pure function of the
public key and the signed bytes, is then computed once per process rather than once per agent.
A ``PeerSigner`` given it enters each state it signs as checked: those bytes under its own
public key verify by Ed25519's correctness, so a state one agent of the process shares costs
the others no check (their window and replay rules still judge it).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Sequence

import nacl.bindings
import nacl.exceptions
import nacl.signing

from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.config.security_settings import SecuritySettings
from swarm_agent.messages import PEER_STATE_SIZE, PeerState, peer_state_signing_context
from swarm_agent.security.keys import Roster, RosterFile, VehicleKey, load_vehicle_key

AUTH_DROP_REASONS = ("unsigned", "unknown_key", "revoked", "out_of_window", "replayed", "bad_signature",
                     "superseded", "verify_budget")

_NEVER = (-float("inf"), -1)  # before any (time, seq)


class CheckedSignatures:
    """The outcomes of the last ``capacity`` signature checks, by (public key, swarm context and
    signed state)."""

    def __init__(self, capacity: int = 4096):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        # ordered, to forget the oldest in O(1): a dict's first item is found by skipping the
        # slots its deletions left, thousands of them at 4,096 entries (3.7 us a call, against 0.4)
        self._outcomes: OrderedDict[bytes, bool] = OrderedDict()

    def outcome(self, key: bytes, payload: bytes) -> bool | None:
        return self._outcomes.get(key + payload)

    def remember(self, key: bytes, payload: bytes, valid: bool) -> None:
        outcomes = self._outcomes
        if len(outcomes) >= self.capacity:
            outcomes.popitem(last=False)  # the oldest
        outcomes[key + payload] = valid


def _order(candidate: tuple[PeerState, bytes, bytes]) -> tuple[float, int]:
    return candidate[0].time_s, candidate[0].seq


class PeerSigner:
    """Signs our own states."""

    def __init__(self, key: VehicleKey, swarm_id: str, checked: CheckedSignatures | None = None):
        self.vehicle_id = key.vehicle_id
        self._signing_key = nacl.signing.SigningKey(key.seed)
        self._public_key = bytes(self._signing_key.verify_key)
        self._context = peer_state_signing_context(swarm_id)
        self._checked = checked  # the process's checks: what we sign is checked for its other agents

    def sign(self, body: bytes) -> bytes:
        """The signed form of an encoded state: ``body`` then its 64-byte signature."""
        signed = body + self._signing_key.sign(self._context + body).signature
        if self._checked is not None:
            self._checked.remember(self._public_key, self._context + signed, True)
        return signed


class PeerVerifier:
    """Admits received states (see the module docstring); one per receiving vehicle."""

    def __init__(self, roster: Roster | RosterFile, swarm_id: str, window_s: float, max_verifications_per_peer: int,
                 checked: CheckedSignatures | None = None):
        self._roster = roster
        self._context = peer_state_signing_context(swarm_id)
        self.window_s = window_s
        self.max_verifications_per_peer = max_verifications_per_peer
        self._last: dict[int, tuple[float, int]] = {}  # vehicle -> (time, seq) of its last admitted state
        self._checked = checked  # shared with the other agents of the process, if any
        self._late: dict[int, PeerState] = {}  # vehicle -> its newest genuine state refused by the window, until taken
        self._signature_checks = self._signature_checks_shared = 0

    def roster(self) -> Roster:
        return self._roster.current() if isinstance(self._roster, RosterFile) else self._roster

    def stats(self) -> dict[str, int]:
        """Roster files re-read (``roster_reloads``), changed files refused (``roster_refused``),
        signatures checked here (``signature_checks``) and found checked by another agent of the
        process (``signature_checks_shared``)."""
        checks = {"signature_checks": self._signature_checks, "signature_checks_shared": self._signature_checks_shared}
        if not isinstance(self._roster, RosterFile):
            return {"roster_reloads": 0, "roster_refused": 0, **checks}
        return {"roster_reloads": self._roster.reloads, "roster_refused": self._roster.refused, **checks}

    def admit(self, candidates: Sequence[tuple[PeerState, bytes]], now_s: float | None,
              drop: Callable[[str], None]) -> list[PeerState]:
        """The states among ``candidates`` (decoded state, signed payload) to deliver, per
        vehicle oldest first; every other is passed to ``drop`` with its reason. ``now_s``
        None (no time base of our own yet) skips the window."""
        roster = self.roster()
        last, window_s = self._last, self.window_s
        by_vehicle: dict[int, list[tuple[PeerState, bytes, bytes]]] = {}
        late: dict[int, tuple[PeerState, bytes, bytes]] = {}  # vehicle -> its newest state beyond the window
        for state, payload in candidates:
            vid = state.vehicle_id
            key = roster.verify_key(vid)
            if key is None:
                drop("revoked" if vid in roster.revoked else "unknown_key")
            elif now_s is not None and not abs(state.time_s - now_s) <= window_s:
                drop("out_of_window")
                if vid not in late or state.seq > late[vid][0].seq:
                    late[vid] = (state, payload, key)
            elif (state.time_s, state.seq) <= last.get(vid, _NEVER):
                drop("replayed")
            elif vid in by_vehicle:
                by_vehicle[vid].append((state, payload, key))
            else:
                by_vehicle[vid] = [(state, payload, key)]
        out: list[PeerState] = []
        for vid, group in by_vehicle.items():
            if len(group) > 1:
                group.sort(key=_order)
            if len(group) <= self.max_verifications_per_peer:
                for state, payload, key in group:
                    if (state.time_s, state.seq) <= last.get(vid, _NEVER):
                        drop("replayed")  # a copy of one admitted just before
                    elif self._verify(payload, key):
                        self._last[vid] = (state.time_s, state.seq)
                        out.append(state)
                    else:
                        drop("bad_signature")
                continue
            tried, admitted = 0, False
            for state, payload, key in reversed(group):
                if admitted:
                    drop("superseded")  # the newest good one is all a tick needs
                elif tried == self.max_verifications_per_peer:
                    drop("verify_budget")
                else:
                    tried += 1
                    if self._verify(payload, key):
                        self._last[vid] = (state.time_s, state.seq)
                        out.append(state)
                        admitted = True
                    else:
                        drop("bad_signature")
        if late:
            self._judge_late(late)
        return out

    def out_of_window(self) -> list[PeerState]:
        """The genuine states refused as out of window since the last call, a vehicle's newest:
        signed with its key and with a seq after the last state admitted from it, so neither a
        forgery nor a recording of an old state is among them (what ``core.clock_watch`` judges
        our clock by)."""
        out = list(self._late.values())
        self._late.clear()
        return out

    def _judge_late(self, late: dict[int, tuple[PeerState, bytes, bytes]]) -> None:
        for vid, (state, payload, key) in late.items():
            admitted = self._last.get(vid)
            if (admitted is None or state.seq > admitted[1]) and self._verify(payload, key):
                self._late[vid] = state

    def _verify(self, payload: bytes, key: bytes) -> bool:
        checked = self._checked
        if checked is not None:
            signed = self._context + payload  # the swarm too: a state valid in one is not in another
            if (known := checked.outcome(key, signed)) is not None:
                self._signature_checks_shared += 1
                return known
        self._signature_checks += 1
        body, signature = payload[:PEER_STATE_SIZE], payload[PEER_STATE_SIZE:]
        try:
            nacl.bindings.crypto_sign_open(signature + self._context + body, key)
            valid = True
        except nacl.exceptions.CryptoError:  # forged or tampered, or a key that is no curve point
            valid = False
        if checked is not None:
            checked.remember(key, signed, valid)
        return valid



def peer_auth_for(security: SecuritySettings, swarm_id: str, vehicle_id: int, key_path: str | None,
                  roster_path: str | None, checked: CheckedSignatures | None = None,
                  ) -> tuple[PeerSigner | None, PeerVerifier | None]:
    """The signer and verifier a vehicle's agent runs with (``(None, None)`` with peer_auth off);
    ConfigError, naming what is missing or wrong, before anything is connected. ``checked``: the
    signature checks shared by the agents of one process."""
    if not security.authenticated:
        return None, None
    missing = [flag for flag, value in (("--peer-key", key_path), ("--peer-roster", roster_path)) if not value]
    if missing:
        raise ConfigError([Violation("peer_auth", (
            f"security.peer_auth = {security.peer_auth!r} needs {' and '.join(missing)} (this vehicle's secret "
            f"key, the swarm's public keys; `swarm-keys generate` makes both), or security.peer_auth = \"off\" "
            f"to share states unauthenticated"))], "[security]")
    key = load_vehicle_key(key_path, vehicle_id)
    roster = RosterFile(roster_path, security.roster_check_period_s)
    listed = roster.current().public_keys.get(vehicle_id)
    if listed != key.public_key or vehicle_id in roster.current().revoked:
        why = ("is not in it" if listed is None else "has another public key there" if listed != key.public_key
               else "is revoked there")
        raise ConfigError([Violation("roster_key", f"roster {roster_path}: vehicle {vehicle_id} {why}; every "
                                                   f"peer would refuse its states")], "[security]")
    return (PeerSigner(key, swarm_id, checked),
            PeerVerifier(roster, swarm_id, security.window_s, security.max_verifications_per_peer, checked))


__all__ = ["AUTH_DROP_REASONS", "CheckedSignatures", "PeerSigner", "PeerVerifier", "peer_auth_for"]
