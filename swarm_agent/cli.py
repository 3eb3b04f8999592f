"""swarm-agent: fly one aircraft of a scenario beside its autopilot, until signalled."""

from __future__ import annotations

import argparse
import sys

from swarm_agent import daemon


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-agent", description=__doc__,
                                epilog="swarm-agent setup-signing --help: give an aircraft its signing key")
    return daemon.add_agent_arguments(p)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["setup-signing"]:
        from swarm_agent.signing_setup import main as setup_signing

        return setup_signing(argv[1:])
    return daemon.serve(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
