"""What authenticating peer states costs a receiver, per state, against the alternatives.

    .venv/bin/python -m benchmarks.bench_peer_auth [--repeat 5] [--number 20000]

Times, in the same run and process, interleaved: admitting a signed state through ``PeerVerifier`` (every
check, the Ed25519 signature by libsodium included); the signature check alone with libsodium
(PyNaCl) and with OpenSSL (``cryptography``); HMAC-SHA256 over the same bytes (the cheaper
scheme not chosen, docs/security.md); signing one state; and refusing the junk a flood sends
without any signature check (unknown vehicle, outside the window, a replay). Best of
``--repeat`` runs of ``--number`` calls each, in microseconds.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import timeit

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from swarm_agent.messages import PEER_STATE_SIZE, PeerState, encode_peer_state, peer_state_signing_context
from swarm_agent.security.keys import Roster, VehicleKey
from swarm_agent.security.peer_auth import PeerSigner, PeerVerifier

SWARM = "bench"
TARGET_US = 50.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--number", type=int, default=20000)
    args = p.parse_args(argv)

    key = VehicleKey(2, b"\x02" * 32)
    signer = PeerSigner(key, SWARM)
    roster = Roster({2: key.public_key})
    seq = iter(range(1, 10**9))

    def fresh() -> tuple[PeerState, bytes]:
        n = next(seq)
        state = PeerState(2, n, 1000.0 + n * 1e-6, (10.0, 20.0), (15.0, 20.0), 0.5, 20.0)
        return state, signer.sign(encode_peer_state(state))

    states = [fresh() for _ in range(args.number * args.repeat + 1)]
    verifier = PeerVerifier(roster, SWARM, 1e9, 4)
    drop = lambda reason: None  # noqa: E731
    it = iter(states)

    def admit():
        verifier.admit([next(it)], 1000.0, drop)

    _, payload = states[0]
    body, signature = payload[:PEER_STATE_SIZE], payload[PEER_STATE_SIZE:]
    context = peer_state_signing_context(SWARM)
    import nacl.bindings

    public_key = key.public_key  # derived from the seed at each access

    def libsodium():
        nacl.bindings.crypto_sign_open(signature + context + body, public_key)

    openssl_key = Ed25519PrivateKey.from_private_bytes(key.seed)
    openssl_public, openssl_signature = openssl_key.public_key(), openssl_key.sign(context + body)

    def openssl():
        openssl_public.verify(openssl_signature, context + body)

    mac_key = b"\x07" * 32
    mac = hmac.new(mac_key, context + body, hashlib.sha256).digest()

    def hmac_sha256():
        hmac.compare_digest(hmac.new(mac_key, context + body, hashlib.sha256).digest(), mac)

    def sign():
        signer.sign(body)

    stranger = (PeerState(9, 1, 1000.0, (0.0, 0.0), (0.0, 0.0), 0.0, 0.0), payload)
    stale = (PeerState(2, 10**9, 0.0, (0.0, 0.0), (0.0, 0.0), 0.0, 0.0), payload)
    replay_verifier = PeerVerifier(roster, SWARM, 1e9, 4)
    replay_verifier.admit([states[-1]], 1000.0, drop)
    window_verifier = PeerVerifier(roster, SWARM, 2.0, 4)

    def unknown():
        verifier.admit([stranger], 1000.0, drop)

    def out_of_window():
        window_verifier.admit([stale], 1000.0, drop)

    def replayed():
        replay_verifier.admit([states[0]], 1000.0, drop)

    cases = [("admit a signed state (PeerVerifier, libsodium)", admit),
             ("Ed25519 check, libsodium (PyNaCl)", libsodium),
             ("Ed25519 check, OpenSSL (cryptography)", openssl),
             ("HMAC-SHA256 check (not chosen)", hmac_sha256),
             ("sign a state (PyNaCl)", sign),
             ("refuse: unknown vehicle", unknown),
             ("refuse: outside the window", out_of_window),
             ("refuse: replayed", replayed)]
    best = {name: float("inf") for name, _ in cases}
    for _ in range(args.repeat):  # interleaved, so that a busy moment of the machine hits every case alike
        for name, fn in cases:
            best[name] = min(best[name], timeit.timeit(fn, number=args.number) / args.number * 1e6)
    rows = list(best.items())
    width = max(len(name) for name, _ in rows)
    sodium = rows[1][1]
    print(f"{'per state':<{width}}  {'us':>7}  {'/ libsodium check':>17}")
    for name, us in rows:
        print(f"{name:<{width}}  {us:7.2f}  {us / sodium:16.2f}x")
    admitted = rows[0][1]
    print(f"admission {admitted:.1f} us against the {TARGET_US:g} us target: {'met' if admitted <= TARGET_US else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
