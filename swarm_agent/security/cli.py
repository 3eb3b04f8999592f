"""swarm-keys: provision and revoke the swarm's peer-state keys (docs/security.md).

    swarm-keys generate --out DIR (--ids 1-8,12 | --config SCENARIO) [--tls --router-host HOST ...]
    swarm-keys revoke ROSTER ID [ID ...]

``generate`` writes ``vehicle-<id>.key`` (secret, mode 600: copy each to its aircraft only) and
``roster.toml`` (public: every agent and ground station); with ``--tls`` also the certificates
of a router with access control (``security/tls.py``: ``<name>.pem`` and its secret
``<name>.tls.key`` for each vehicle, the router, an observer, a ground station and a simulator). ``revoke`` lists ids in the roster's
``revoked``; agents flying with that roster file refuse those vehicles' states within
``[security] roster_check_period_s``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from swarm_agent.config.errors import ConfigError
from swarm_agent.exit_codes import EXIT_OK, run_subcommand
from swarm_agent.messages import MAX_VEHICLE_ID
from swarm_agent.security.keys import Roster, generate_keys, load_roster


def vehicle_ids(text: str) -> list[int]:
    """``"1-3,7"`` -> ``[1, 2, 3, 7]``."""
    out: set[int] = set()
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            a, b = int(low), int(high if dash else low)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part!r}: expected an id or a range like 1-8") from None
        if not 1 <= a <= b <= MAX_VEHICLE_ID:
            raise argparse.ArgumentTypeError(f"{part!r}: ids are 1..{MAX_VEHICLE_ID}, low to high")
        out.update(range(a, b + 1))
    return sorted(out)


def cmd_generate(args) -> int:
    if args.config:
        from swarm_agent.config.scenario import load_scenario

        ids = [v.id for v in load_scenario(args.config).vehicles]
    else:
        ids = args.ids
    out = Path(args.out)
    existing = [p for p in (out / "roster.toml", *(out / f"vehicle-{i}.key" for i in ids)) if p.exists()]
    if existing and not args.force:
        raise ConfigError([f"--out: {existing[0]} exists; keys are not overwritten without --force"], "swarm-keys")
    generate_keys(ids, out)
    print(f"{len(ids)} vehicle keys and roster.toml written to {out}/ (copy vehicle-<id>.key to that aircraft only)")
    if args.tls:
        from swarm_agent.security.tls import READERS, TRUTH_WRITER, generate_tls, vehicle_name

        generate_tls(out, [*(vehicle_name(i) for i in ids), *READERS, TRUTH_WRITER], args.router_host or ["localhost"])
        print(f"TLS certificates written to {out}/ (ca.key is the authority's secret: keep it off every aircraft)")
    return EXIT_OK


def cmd_revoke(args) -> int:
    path = Path(args.roster)
    roster = load_roster(path)
    revoked = Roster(roster.public_keys, roster.revoked | set(args.ids))
    tmp = path.with_name(path.name + ".new")
    tmp.write_text(revoked.to_toml(), encoding="utf-8")
    os.replace(tmp, path)  # agents watching the file never read half of it
    print(f"{path}: revoked {sorted(revoked.revoked)}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm-keys", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="a fresh key for each vehicle, and their roster")
    gen.add_argument("--out", required=True, help="directory for vehicle-<id>.key and roster.toml")
    which = gen.add_mutually_exclusive_group(required=True)
    which.add_argument("--ids", type=vehicle_ids, help="vehicle ids, e.g. 1-8,12")
    which.add_argument("--config", help="a scenario: one key per vehicle in it")
    gen.add_argument("--force", action="store_true", help="overwrite keys already there")
    gen.add_argument("--tls", action="store_true", help="also a certificate authority and certificates for a router")
    gen.add_argument("--router-host", action="append", metavar="HOST",
                     help="with --tls: a name or address agents reach the router by (repeatable; default localhost)")
    gen.set_defaults(func=cmd_generate)
    rev = sub.add_parser("revoke", help="refuse these vehicles' states from now on")
    rev.add_argument("roster")
    rev.add_argument("ids", nargs="+", type=int)
    rev.set_defaults(func=cmd_revoke)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_subcommand(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
