"""swarm-sitl: simulated ArduPlane-like fixed-wing aircraft behind MAVLink endpoints.

Prints one line per aircraft on stdout when its endpoint is ready (``sim_bridge.sitl.launch``).
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import signal
import sys

os.environ.setdefault("MAVLINK20", "1")

from sim_bridge.sitl.adsb import read_traffic_file  # noqa: E402
from sim_bridge.sitl.clock import SimClock  # noqa: E402
from sim_bridge.sitl.config import VehicleConfig, default_endpoint  # noqa: E402
from sim_bridge.sitl.launch import ready_line  # noqa: E402
from sim_bridge.sitl.runner import SitlRunner  # noqa: E402
from sim_bridge.sitl.truth import TRUTH_RATE_HZ  # noqa: E402
from swarm_agent.autopilots import arduplane  # noqa: E402
from swarm_agent.config.agent_settings import AgentSettings  # noqa: E402
from swarm_agent.config.errors import ConfigError  # noqa: E402
from swarm_agent.config.signing_key import read_key_file  # noqa: E402
from swarm_agent.core.frames import GeoOrigin  # noqa: E402
from swarm_agent.messages import valid_swarm_id  # noqa: E402


def _floats(text: str, n_min: int, n_max: int) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not n_min <= len(values) <= n_max:
        raise argparse.ArgumentTypeError(f"expected {n_min}..{n_max} numbers, got {text!r}")
    return values


def _geo(text: str) -> GeoOrigin:
    return GeoOrigin(*_floats(text, 2, 3))


def _start(text: str) -> list[float]:
    return _floats(text, 2, 3)


def _mode(text: str) -> int:
    try:
        return arduplane.MODE_NUMBERS[text.upper()]
    except KeyError:
        raise argparse.ArgumentTypeError(f"unknown Plane mode {text!r}") from None


def _swarm_id(text: str) -> str:
    if not valid_swarm_id(text):
        raise argparse.ArgumentTypeError(f"one key chunk of letters, digits, '_', '.', '-', got {text!r}")
    return text


def _stream_phase(text: str) -> float:
    try:
        phase = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= phase < 1.0:
        raise argparse.ArgumentTypeError(f"a fraction of the period in [0, 1), got {text!r}")
    return phase


def build_parser() -> argparse.ArgumentParser:
    d = VehicleConfig  # its defaults are the command line's
    p = argparse.ArgumentParser(prog="swarm-sitl", description=__doc__,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--instance", type=int, default=0, help="instance I: sysid I+1, TCP 5760+10*I")
    p.add_argument("--count", type=int, default=1, help="aircraft in this process (instances I..I+N-1)")
    p.add_argument("--sysid", type=int, action="append", default=[],
                   help="system id of the first aircraft (default I+1; the others follow), or once per aircraft")
    p.add_argument("--endpoint", action="append", default=[],
                   help="MAVLink endpoint, once per aircraft (tcpin:/udpin:/udpout:HOST:PORT; port 0 = any)")
    p.add_argument("--home", type=_geo, default=d.home, help="home LAT,LON[,ALT_AMSL]")
    p.add_argument("--swarm-origin", type=_geo, help="origin LAT,LON[,ALT] of the East/North frame (default home)")
    p.add_argument("--start", type=_start, action="append", default=[],
                   help="initial EAST,NORTH[,HEADING_DEG] in the frame, once per aircraft")
    p.add_argument("--heading-deg", type=float, default=d.start_heading_deg, help="initial heading, clockwise from north")
    p.add_argument("--alt", type=float, default=d.start_alt_rel_m, help="initial altitude above home, m")
    p.add_argument("--airspeed", type=float, default=d.airspeed_m_s, help="cruise airspeed, m/s")
    p.add_argument("--airspeed-min", type=float, default=d.airspeed_min_m_s)
    p.add_argument("--airspeed-max", type=float, default=d.airspeed_max_m_s)
    p.add_argument("--bank-limit-deg", type=float, default=d.bank_limit_deg, help="ROLL_LIMIT_DEG")
    p.add_argument("--roll-tc", type=float, default=d.roll_tc_s, help="bank time constant, s (0 = ideal)")
    p.add_argument("--roll-delay", type=float, default=d.roll_delay_s, help="bank dead time, s (0 = none)")
    p.add_argument("--turn-efficiency", type=float, default=d.turn_efficiency,
                   help="turn rate at a bank over g*tan(bank)/V (1 = coordinated turn)")
    p.add_argument("--wind", type=lambda t: _floats(t, 2, 3),
                   default=[d.wind_speed_m_s, d.wind_from_deg, d.wind_turbulence_m_s],
                   help="wind SPEED_M_S,FROM_DEG[,TURBULENCE_M_S] (SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB)")
    p.add_argument("--loiter-radius", type=float, default=d.loiter_radius_m, help="WP_LOITER_RAD, m (negative = CCW)")
    p.add_argument("--guided-timeout", type=float, default=d.guided_timeout_s,
                   help="simulated s after the last bank setpoint before GUIDED flies back to its target point (0 = never)")
    p.add_argument("--clock-skew", action="append", default=[], type=lambda t: _floats(t, 4, 4),
                   metavar="SYSID,FROM_S,TO_S,SKEW_S",
                   help="aircraft SYSID's reported UTC runs SKEW_S off between simulated FROM_S and TO_S (repeatable)")
    p.add_argument("--mode", type=_mode, default=d.initial_mode, help="initial Plane mode")
    p.add_argument("--armed", action="store_true", help="start armed")
    p.add_argument("--ground-start", action="store_true",
                   help="start on the ground at home, disarmed, as the firmware's SITL: GPS fix at 10 s, ready to "
                        "arm at 23 s; TAKEOFF mode and arming take it to TKOFF_ALT")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--start-epoch", type=float,
                   help="Unix time of simulated time 0, shared by all SITLs of a run (default: now)")
    p.add_argument("--signing-key", help="MAVLink 2 signing passphrase (key = SHA-256 of it, as MAVProxy)")
    p.add_argument("--signing-key-hex", help="MAVLink 2 signing key as 64 hex digits")
    p.add_argument("--signing-key-store",
                   help="file that keeps the key SETUP_SIGNING sets, as the firmware's storage keeps it: its key "
                        "(mode 0600) is required from the start, rewritten at each SETUP_SIGNING, removed by an "
                        "all-zero key; {sysid} is replaced (needed with --count > 1)")
    p.add_argument("--traffic", help="aircraft outside the swarm on every aircraft's ADS-B list: a JSON file of "
                                      "a scenario's [[intruders]] (swarm-sim run writes it)")
    p.add_argument("--tlog", help="telemetry log path ({sysid} is replaced; suffixed per aircraft if N>1)")
    p.add_argument("--truth-zenoh", action="store_true", help="publish ground truth on Zenoh")
    p.add_argument("--zenoh", help="Zenoh settings file, as swarm-agent's --zenoh (implies --truth-zenoh)")
    p.add_argument("--zenoh-mode", default="peer", choices=["peer", "client"])
    p.add_argument("--zenoh-connect", action="append", default=[], help="Zenoh endpoint to connect to")
    p.add_argument("--zenoh-listen", action="append", default=[], help="Zenoh endpoint to listen on")
    p.add_argument("--swarm-id", type=_swarm_id, default=AgentSettings.swarm_id, help="swarm id in swarm/<swarm_id>/truth/<sysid>")
    p.add_argument("--truth-rate-hz", type=float, default=TRUTH_RATE_HZ, help="truth samples per simulated second")
    p.add_argument("--stream-phase", type=_stream_phase, default=None,
                   help="where in each stream's period its messages go out, a fraction in [0, 1) "
                        "(default: set by the first aircraft's sysid, golden-ratio spacing)")
    p.add_argument("--log-level", default="INFO")
    return p


def _signing_key(args) -> bytes | None:
    if args.signing_key_hex:
        key = bytes.fromhex(args.signing_key_hex)
        if len(key) != 32:
            raise SystemExit("--signing-key-hex needs 32 bytes (64 hex digits)")
        return key
    if args.signing_key:
        return hashlib.sha256(args.signing_key.encode()).digest()
    return None


def _stored_key(args, sysid: int) -> tuple[str | None, bytes | None]:
    """(the aircraft's key store, the key in it) for --signing-key-store."""
    template = args.signing_key_store
    if not template:
        return None, None
    if args.count > 1 and "{sysid}" not in template:
        raise SystemExit("--signing-key-store needs {sysid} in its path with --count > 1")
    path = template.replace("{sysid}", str(sysid))
    try:
        return path, read_key_file(path, "--signing-key-store") if os.path.exists(path) else None
    except ConfigError as exc:
        raise SystemExit(str(exc)) from None


def _tlog_path(template: str | None, sysid: int, count: int) -> str | None:
    if not template:
        return None
    if "{sysid}" in template:
        return template.replace("{sysid}", str(sysid))
    if count == 1:
        return template
    root, ext = os.path.splitext(template)
    return f"{root}-{sysid}{ext or '.tlog'}"


def vehicle_configs(args) -> list[VehicleConfig]:
    if args.count < 1:
        raise SystemExit("--count must be >= 1")
    if len(args.endpoint) > args.count or len(args.start) > args.count:
        raise SystemExit("more --endpoint/--start options than aircraft")
    key = _signing_key(args)
    if key is not None and args.signing_key_store:
        raise SystemExit("--signing-key-store keeps the key SETUP_SIGNING sets: not with --signing-key(-hex)")
    if len(args.sysid) > 1 and len(args.sysid) != args.count:
        raise SystemExit(f"--sysid given {len(args.sysid)} times for {args.count} aircraft: once, or once per aircraft")
    if len(set(args.sysid)) != len(args.sysid):
        raise SystemExit(f"--sysid values repeat: {args.sysid}")
    if args.ground_start and (args.armed or args.start):
        raise SystemExit("--ground-start begins disarmed at home: not with --armed or --start")
    first_sysid = args.sysid[0] if args.sysid else args.instance + 1
    skews: dict[int, list[tuple[float, float, float]]] = {}
    for sysid, start, end, skew in args.clock_skew:
        skews.setdefault(int(sysid), []).append((start, end, skew))
    traffic = read_traffic_file(args.traffic) if args.traffic else ()
    configs = []
    for k in range(args.count):
        sysid = args.sysid[k] if len(args.sysid) > 1 else first_sysid + k
        if not 1 <= sysid <= 255:
            raise SystemExit(f"system id {sysid} outside 1..255")
        start = args.start[k] if k < len(args.start) else [0.0, 0.0]
        store, stored_key = _stored_key(args, sysid)
        configs.append(VehicleConfig(
            sysid=sysid, home=args.home, swarm_origin=args.swarm_origin,
            start_east_m=start[0], start_north_m=start[1],
            start_heading_deg=start[2] if len(start) > 2 else args.heading_deg,
            start_alt_rel_m=args.alt, airspeed_m_s=args.airspeed, airspeed_min_m_s=args.airspeed_min,
            airspeed_max_m_s=args.airspeed_max, bank_limit_deg=args.bank_limit_deg, roll_tc_s=args.roll_tc,
            roll_delay_s=args.roll_delay, turn_efficiency=args.turn_efficiency,
            wind_speed_m_s=args.wind[0], wind_from_deg=args.wind[1],
            wind_turbulence_m_s=args.wind[2] if len(args.wind) > 2 else 0.0, loiter_radius_m=args.loiter_radius,
            guided_timeout_s=args.guided_timeout, initial_mode=args.mode, armed=args.armed,
            ground_start=args.ground_start,
            endpoint=args.endpoint[k] if k < len(args.endpoint) else default_endpoint(args.instance + k),
            signing_key=stored_key or key, signing_key_store=store, tlog_path=_tlog_path(args.tlog, sysid, args.count),
            clock_skews=tuple(skews.get(sysid, ())), traffic=traffic))
    return configs


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not args.speedup > 0:
        raise SystemExit("--speedup must be > 0")
    clock = SimClock(speedup=args.speedup, epoch_unix_s=args.start_epoch)
    publisher = None
    if args.truth_zenoh or args.zenoh:
        from sim_bridge.sitl.truth_zenoh import ZenohTruthConfig, ZenohTruthPublisher

        publisher = ZenohTruthPublisher(ZenohTruthConfig(
            swarm_id=args.swarm_id, settings_path=args.zenoh, mode=args.zenoh_mode,
            connect=tuple(args.zenoh_connect), listen=tuple(args.zenoh_listen)))
    try:
        runner = SitlRunner(vehicle_configs(args), clock,
                            truth_sink=publisher.publish if publisher else None,
                            truth_rate_hz=args.truth_rate_hz, stream_phase=args.stream_phase)
        signal.signal(signal.SIGTERM, lambda *_: runner.stop_event.set())
        signal.signal(signal.SIGINT, lambda *_: runner.stop_event.set())
        for v in runner.vehicles:
            print(ready_line(v.sysid, v.endpoint.bound_url), flush=True)
        runner.run()
    finally:
        if publisher is not None:
            publisher.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
