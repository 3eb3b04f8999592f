"""Exit status of the project's programs, one meaning each (scripts and CI branch on them), and
how a program says why it ends with one."""

from __future__ import annotations

import sys

from swarm_agent.config.errors import ConfigError

EXIT_OK = 0  # done; for swarm-sim: the run completed with no separation violation
EXIT_CONFIG = 2  # configuration refused (argparse also exits 2 on bad arguments)
EXIT_SEPARATION_VIOLATION = 3  # swarm-sim: a pair came closer than r, or auxiliaries closer than r_alpha
EXIT_AUTOPILOT = 4  # swarm-agent: the autopilot refused a start-up command or never answered
EXIT_PROCESS_FAILED = 4  # swarm-sim: a SITL or agent process died (multi-process runs)
EXIT_NOT_READY = 5  # swarm-sim: the swarm was not ready in time (multi-process runs)
EXIT_SOAK_UNHEALTHY = 6  # swarm-sim soak: separation held, but a process grew or a fault was never recovered from
EXIT_INTERRUPTED = 130  # stopped by Ctrl-C / SIGINT (the shell convention, 128 + 2)


def failed(error: BaseException, code: int = EXIT_CONFIG) -> int:
    """``error: <error>`` on standard error, and ``code``, the exit status that says what failed."""
    print(f"error: {error}", file=sys.stderr)
    return code


def run_subcommand(parser, argv: list[str] | None) -> int:
    """A program of subcommands (``swarm-sim``, ``swarm-keys``): ``argv`` parsed, the subcommand
    it names run (the ``func`` its parser set), a refused configuration printed and answered
    EXIT_CONFIG."""
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        return failed(exc)
