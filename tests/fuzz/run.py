"""Run one fuzz target under atheris (libFuzzer) and summarise the run on one line.

    python -m tests.fuzz.run peer_decoder --runs 1000000
    python -m tests.fuzz.run sitl_commands --seconds 600 --out /tmp/sitl-inputs
    python -m tests.fuzz.run sitl_commands --minimise /tmp/sitl-inputs

A target is a module ``tests/fuzz/<name>.py`` with ``check(data: bytes)``, which raises when
the contract is broken, and ``seeds()``, valid inputs to start from. The committed corpus
``tests/fuzz/corpus/<name>/`` (seeds and minimised finds) starts every run; new inputs go to
``--out`` (a temporary directory by default), and ``--minimise DIR`` merges DIR into the
corpus keeping only inputs that add coverage. A crash, hang (``TIMEOUT_S``) or RSS past
``RSS_LIMIT_MB`` stops the run, its input saved as ``<artifacts>/crash-<sha1>`` (or timeout-,
oom-).

libFuzzer exits the process it runs in, so it runs in a child; the parent passes its log
through and ends with one line: ``fuzz <name>: <inputs> inputs in <s> s (<n> inputs/s),
coverage <edges> edges <features> features, rss <start> MB at start <end> MB at end: ok``
(or the failure).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import logging
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FUZZ = Path(__file__).resolve().parent
ROOT = FUZZ.parent.parent
CORPUS = FUZZ / "corpus"
# target -> the packages whose coverage guides it
TARGETS = {
    "peer_decoder": ("swarm_agent",),
    "mavlink_handling": ("swarm_agent",),
    "sitl_commands": ("sim_bridge",),
    "config_loader": ("swarm_agent", "sim_bridge"),
}
RSS_LIMIT_MB = 2048  # far above a healthy run (about 200 MB): growth past it is a leak
TIMEOUT_S = 10  # one input taking longer is a hang
MAX_LEN = 4096

_STATUS = re.compile(r"^#(\d+)\s+(INITED|NEW|REDUCE|pulse|DONE)\s.*?cov: (\d+) ft: (\d+).*?rss: (\d+)Mb")


def seed_name(data: bytes) -> str:
    return f"seed-{hashlib.sha1(data).hexdigest()[:16]}"


def write_seeds(name: str) -> int:
    """The target's seeds into its corpus, each named by its content."""
    seeds = importlib.import_module(f"tests.fuzz.{name}").seeds()
    corpus = CORPUS / name
    corpus.mkdir(parents=True, exist_ok=True)
    for data in seeds:
        (corpus / seed_name(data)).write_bytes(data)
    return len(seeds)


def _engine(name: str, libfuzzer_args: list[str]) -> None:
    import atheris

    logging.disable(logging.CRITICAL)  # the project's warnings on dropped input, once per input
    with atheris.instrument_imports(include=list(TARGETS[name])):
        target = importlib.import_module(f"tests.fuzz.{name}")
    # libFuzzer runs argv[0] again to merge: the supervisor's wrapper back into this engine
    atheris.Setup([os.environ.get("FUZZ_ENGINE", sys.argv[0]), *libfuzzer_args], target.check)
    atheris.Fuzz()


def _libfuzzer_args(args, out: Path) -> list[str]:
    corpus = CORPUS / args.target
    if args.minimise:
        return ["-merge=1", str(corpus), str(args.minimise)]
    dirs = [str(out), str(corpus)]
    limits = [f"-rss_limit_mb={RSS_LIMIT_MB}", f"-timeout={TIMEOUT_S}", f"-max_len={MAX_LEN}",
              f"-artifact_prefix={args.artifacts}/", "-print_final_stats=1", f"-seed={args.seed}"]
    if args.runs:
        limits.append(f"-runs={args.runs}")
    if args.seconds:
        limits.append(f"-max_total_time={args.seconds}")
    return [*dirs, *limits]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz.run", description=__doc__.split("\n\n")[0])
    parser.add_argument("target", choices=sorted(TARGETS))
    parser.add_argument("--runs", type=int, default=0, help="inputs to run (0: until --seconds or a failure)")
    parser.add_argument("--seconds", type=int, default=0, help="stop after this long")
    parser.add_argument("--out", type=Path, help="where new inputs go (default: a temporary directory)")
    parser.add_argument("--artifacts", type=Path, default=Path("."), help="where a failing input is saved")
    parser.add_argument("--seed", type=int, default=1, help="libFuzzer's random seed")
    parser.add_argument("--minimise", type=Path, metavar="DIR", help="merge DIR's inputs into the corpus")
    parser.add_argument("--write-seeds", action="store_true", help="(re)write the target's seeds into its corpus")
    parser.add_argument("--quiet", action="store_true", help="only the summary line (and a failure's log)")
    parser.add_argument("--engine", action="store_true", help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args(argv)
    if args.engine:
        _engine(args.target, rest)
        return 0
    if args.write_seeds:
        print(f"{write_seeds(args.target)} seeds in {CORPUS / args.target}")
        return 0
    with tempfile.TemporaryDirectory(prefix=f"fuzz-{args.target}-") as tmp:
        out = args.out or Path(tmp) / "inputs"
        out.mkdir(parents=True, exist_ok=True)
        args.artifacts.mkdir(parents=True, exist_ok=True)
        engine = Path(tmp) / "engine"
        engine.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m tests.fuzz.run {args.target} --engine "$@"\n')
        engine.chmod(0o755)
        return _supervise(args, _libfuzzer_args(args, out), engine, tmp)


def _supervise(args, libfuzzer_args: list[str], engine: Path, tmp: str) -> int:
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    env = dict(os.environ, MAVLINK20="1", FUZZ_ENGINE=str(engine), FUZZ_TMPDIR=tmp, PYTHONPATH=path)
    cmd = [sys.executable, "-m", "tests.fuzz.run", args.target, "--engine", *libfuzzer_args]
    started = time.monotonic()
    first = last = None
    log = []
    with subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.STDOUT, stdout=subprocess.PIPE, text=True,
                          errors="replace") as child:
        for line in child.stdout:
            log.append(line)
            if not args.quiet:
                sys.stdout.write(line)
                sys.stdout.flush()
            m = _STATUS.match(line)
            if m:
                status = (int(m[1]), int(m[3]), int(m[4]), int(m[5]))
                first = first or status
                last = status
    wall = time.monotonic() - started
    failed = child.returncode != 0
    if failed and args.quiet:
        sys.stdout.writelines(log[-60:])
    if args.minimise:
        print(f"fuzz {args.target}: merged into {CORPUS / args.target}: {'failed' if failed else 'ok'}")
        return child.returncode
    inputs, edges, features, rss_end = last or (0, 0, 0, 0)
    rss_start = first[3] if first else 0
    outcome = f"failed (exit {child.returncode}), input in {args.artifacts}" if failed else "ok"
    print(f"fuzz {args.target}: {inputs} inputs in {wall:.1f} s ({inputs / max(wall, 1e-9):.0f} inputs/s), "
          f"coverage {edges} edges {features} features, rss {rss_start} MB at start {rss_end} MB at end: {outcome}",
          flush=True)
    return child.returncode


if __name__ == "__main__":
    sys.exit(main())
