"""swarm-agent setup-signing: give one aircraft's autopilot its MAVLink 2 signing key, check that
it took, and keep the key in the file its agent reads (``--signing-key-file``).

Run once per aircraft, over a link the operator trusts (the autopilot's USB or SERIAL0, which
ArduPilot reads unsigned whatever its key). The key is the one in ``--key-file`` if that file
exists, else a new one (``--new`` makes a new one anyway: a rotation). SETUP_SIGNING is sent
signed with the key the file held before (or ``--current-key-file``'s), so that a link on which
the autopilot already requires its key takes it too. It took when a request signed with the
new key is answered signed with it: pymavlink decodes nothing else once the key is set. A new
key is written to ``<key-file>.new`` before it is sent and renamed over the key file once it
took, so that a key the autopilot may hold is never lost.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported (MAVLink 2 framing)
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarm_agent.autopilots.base import AutopilotError, ErrorKind  # noqa: E402
from swarm_agent.config.errors import ConfigError  # noqa: E402
from swarm_agent.config.signing_key import new_key, read_key_file, write_key_file  # noqa: E402
from swarm_agent.exit_codes import EXIT_AUTOPILOT, EXIT_CONFIG, EXIT_OK  # noqa: E402

GCS_SYSTEM = 255  # the operator's tool speaks as a ground station
GCS_COMPONENT = mavlink.MAV_COMP_ID_MISSIONPLANNER
SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01: signature timestamps count 10 µs from there


@dataclass(frozen=True)
class SigningSetup:
    url: str  # pymavlink URL of the trusted link
    key: bytes
    current_key: bytes | None = None  # what the autopilot may require now; SETUP_SIGNING is signed with it
    system_id: int | None = None  # None: the first autopilot heard
    timeout_s: float = 10.0  # wall seconds for each of: a heartbeat, the check


def _signature_timestamp(msg) -> int:
    """The timestamp of a signed message's signature (0 for an unsigned one)."""
    buf = msg.get_msgbuf()
    if not msg.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED:
        return 0
    return int.from_bytes(buf[-12:-6], "little")


def _wait(conn, what: str, match, timeout_s: float, url: str, kind: ErrorKind):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_type() != "BAD_DATA" and match(m):
            return m
    raise AutopilotError(kind, f"{url}: no {what} within {timeout_s:g} s")


def setup_signing(setup: SigningSetup) -> int:
    """Send SETUP_SIGNING over a link of our own to ``setup.url`` and check it took
    (``give_key``); the autopilot's system id."""
    conn = mavutil.mavlink_connection(setup.url, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT,
                                      retries=3)
    try:
        return give_key(conn, setup)
    finally:
        conn.close()


def give_key(conn, setup: SigningSetup) -> int:
    """Send SETUP_SIGNING over the open link ``conn`` and check it took; the autopilot's system
    id. ``conn`` signs with the new key afterwards. AutopilotError NO_LINK if no autopilot is
    heard, BAD_SIGNATURE if it does not answer signed with the new key."""
    if setup.current_key is not None:  # read whatever comes: nothing is trusted before the check
        conn.setup_signing(setup.current_key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)

    def autopilot(m) -> bool:
        return (m.get_type() == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
                and setup.system_id in (None, m.get_srcSystem()))

    heartbeat = _wait(conn, "autopilot HEARTBEAT", autopilot, setup.timeout_s, setup.url, ErrorKind.NO_LINK)
    sysid = heartbeat.get_srcSystem()
    # not behind the autopilot's clock, which at a speed-up or after a reboot may run ahead of ours
    timestamp = max(int((time.time() - SIGNING_EPOCH_S) * 100_000), _signature_timestamp(heartbeat) + 1)
    conn.mav.setup_signing_send(sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, list(setup.key), timestamp)
    conn.setup_signing(setup.key, sign_outgoing=True, initial_timestamp=timestamp)

    def answered(m) -> bool:
        return (m.get_srcSystem() == sysid and m.get_type() == "COMMAND_ACK"
                and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)

    not_taken = ErrorKind.BAD_SIGNATURE
    _wait(conn, "HEARTBEAT signed with the new key (SETUP_SIGNING not taken: on a link where the autopilot "
          "requires its key, give that key with --current-key-file, or use its USB or SERIAL0)",
          lambda m: autopilot(m) and m.get_srcSystem() == sysid, setup.timeout_s, setup.url, not_taken)
    conn.mav.command_long_send(sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    _wait(conn, "answer signed with the new key to a signed REQUEST_MESSAGE", answered, setup.timeout_s,
          setup.url, not_taken)
    return sysid


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-agent setup-signing", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mavlink", required=True, help="pymavlink URL of a trusted link to the autopilot "
                                                    "(its USB or SERIAL0; e.g. /dev/ttyACM0 or tcp:127.0.0.1:5760)")
    p.add_argument("--key-file", required=True, help="the aircraft's key file: its key is sent if it exists, "
                                                     "else a new key is written there (mode 0600)")
    p.add_argument("--new", action="store_true", help="a new key even if the key file exists (rotation)")
    p.add_argument("--current-key-file", help="the key the autopilot requires now, if not the key file's")
    p.add_argument("--sysid", type=int, help="the autopilot's system id (default: the first autopilot heard)")
    p.add_argument("--timeout", type=float, default=SigningSetup.timeout_s,
                   help="wall seconds to wait for a heartbeat, then for the check")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    path = Path(args.key_file)
    pending = path.with_name(path.name + ".new")
    try:
        current = read_key_file(args.current_key_file, "--current-key-file") if args.current_key_file else None
        old = read_key_file(path, "--key-file") if path.exists() else None
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    fresh = old is None or args.new
    key = new_key() if fresh else old
    if fresh:
        try:
            write_key_file(pending, key)
        except OSError as exc:
            print(f"error: --key-file: cannot write {pending}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_CONFIG
    try:
        sysid = setup_signing(SigningSetup(args.mavlink, key, current if current is not None else old,
                                           args.sysid, args.timeout))
    except (AutopilotError, OSError) as exc:
        kept = f"; the key sent is in {pending}" if fresh else ""
        print(f"error: {exc}{kept}", file=sys.stderr)
        return EXIT_AUTOPILOT
    if fresh:
        os.replace(pending, path)
    print(f"system {sysid}: signing key {'set up' if fresh else 'sent again'} and checked "
          f"(a signed request answered, signed); key in {path}")
    return EXIT_OK
