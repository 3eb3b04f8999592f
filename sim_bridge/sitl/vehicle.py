"""The MAVLink vehicle: an ArduPlane-like autopilot around the kinematic flight model.

The one object the runner drives: it steps the aircraft (``flight``), streams its telemetry on
the simulated clock (``streams``, messages from ``telemetry``) and dispatches each message it
receives to a handler: commands (``commands``), the parameter, mission and file services
(``services``), setpoints and stream requests (here).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

from sim_bridge.sitl import commands, services, streams, telemetry
from sim_bridge.sitl.adsb import AdsbList
from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.flight import Flight
from sim_bridge.sitl.mission import Mission
from sim_bridge.sitl.model import AircraftState
from sim_bridge.sitl.parameters import vehicle_params
from sim_bridge.sitl.tlog import Tlog
from sim_bridge.sitl.transport import (SIGNING_TIMESTAMP_MAX, Endpoint, RxStats, SigningConfig, StatsLog, mavlink,
                                      signing_timestamp_now)
from sim_bridge.sitl.truth import TruthState
from swarm_agent.config.signing_key import write_key_file
from swarm_agent.core.frames import heading_cw_from_north_to_phi

log = logging.getLogger("sitl.vehicle")

COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
_STATS_REPORT_PERIOD_S = 10.0


class Vehicle:
    """One simulated ArduPlane behind one MAVLink endpoint."""

    def __init__(self, config: VehicleConfig, clock: SimClock, speedup: float = 1.0,
                 stream_phase: float | None = None) -> None:
        self.config = config
        self.clock = clock
        self.sysid = config.sysid
        self.stats = RxStats()
        self.counter = StatsLog(self.stats, f"sysid {config.sysid}")
        signing = SigningConfig(config.signing_key) if config.signing_key else None
        self.endpoint = Endpoint(config.endpoint, self.counter, signing)
        self.enc = mavlink.MAVLink(None, self.sysid, COMPONENT_ID)
        if signing is not None:
            self.enc.signing.secret_key = signing.key
            self.enc.signing.sign_outgoing = True
            self.enc.signing.link_id = signing.link_id
            log.info("sysid %d: MAVLink 2 signing on: unsigned input refused but RADIO_STATUS", self.sysid)
        self.tlog = Tlog(config.tlog_path) if config.tlog_path else None
        # the phase of its streams: its own by its sysid, or its SITL process's (runner.py)
        self.streams = streams.StreamScheduler(streams.phase_for_sysid(self.sysid) if stream_phase is None
                                               else stream_phase)
        self.params = vehicle_params(config, speedup, self.stats, clock)
        self.params.on_change = self._param_changed
        self.flight = Flight(config, self.params, clock, self.statustext)
        self.mission = Mission()
        self._after_ack: list[Callable[[], None]] = []
        self._last_stats_total = 0
        self._next_stats_report_s = _STATS_REPORT_PERIOD_S
        self.adsb = AdsbList(config.traffic, config.frame_origin) if config.traffic else None

    @property
    def state(self) -> AircraftState:
        """The aircraft's true state."""
        return self.flight.state

    def _param_changed(self, name: str, value: float) -> None:
        log.info("sysid %d: parameter %s = %g", self.sysid, name, value)
        self.flight.param_changed(name, value)

    # ----------------------------------------------------------------- simulation
    def next_output_s(self) -> float | None:
        """Simulated time the next telemetry message is due (None: no stream is on)."""
        due = self.streams.soonest_s()
        if self.adsb is None:
            return due
        return self.adsb.next_due_s() if due is None else min(due, self.adsb.next_due_s())

    def step(self) -> None:
        """One physics step at the clock's current time, then the telemetry that is due."""
        self.advance()
        self.send_due()

    def advance(self) -> None:
        """One physics step at the clock's current time (and a mission upload's)."""
        self.flight.step()
        if self.mission.upload is not None:
            services.mission_upload_step(self)

    def send_due(self) -> None:
        """The telemetry due at the clock's current time, of the state the step reached."""
        now = self.clock.sim_s
        due = self.streams.due(now)
        if due:
            nav = self.nav()  # one state for every message of this step
            with self.endpoint.coalesced():
                for msg_id in due:
                    self.send_message_by_id(msg_id, nav)
        if self.adsb is not None:
            for msg in self.adsb.messages(self.enc, now, (self.state.east_m, self.state.north_m)):
                self.send(msg)
        if now >= self._next_stats_report_s:
            self._next_stats_report_s = now + _STATS_REPORT_PERIOD_S
            self._report_stats()

    def _report_stats(self) -> None:
        total = self.stats.total_dropped()
        if total == self._last_stats_total:
            return
        self._last_stats_total = total
        s = self.stats
        log.warning("sysid %d: rx stats %s", self.sysid, s.summary())
        self.statustext(mavlink.MAV_SEVERITY_WARNING,
                        f"RX drop {total}: crc{s.bad_crc} sig{s.bad_signature} "
                        f"cmd{s.bad_command + s.unsupported_command}")

    def nav(self) -> telemetry.Nav:
        return telemetry.snapshot(self.flight, self.clock)

    def truth(self) -> TruthState:
        s, f = self.state, self.flight
        lat, lon = telemetry.geodetic_position(f)
        ve, vn = s.ground_velocity_en(f.mparams)
        return TruthState(
            sysid=self.sysid, mode=f.mode, armed=f.armed, sim_time_s=self.clock.sim_s,
            lat_deg=float(lat), lon_deg=float(lon), east_m=s.east_m, north_m=s.north_m,
            alt_m=s.alt_m, heading_cw_from_north_rad=s.heading_rad,
            phi_ccw_from_east_rad=float(heading_cw_from_north_to_phi(s.heading_rad)),
            bank_rad=s.bank_rad, airspeed_m_s=s.airspeed_m_s, groundspeed_m_s=math.hypot(ve, vn),
            vel_east_m_s=ve, vel_north_m_s=vn, yaw_rate_rad_s=s.yaw_rate_rad_s)

    # ----------------------------------------------------------------- sending
    def send(self, msg) -> None:
        if self.enc.signing.sign_outgoing:
            self.enc.signing.timestamp = max(self.enc.signing.timestamp, signing_timestamp_now())
        buf = msg.pack(self.enc)
        self.enc.seq = (self.enc.seq + 1) % 256
        self.endpoint.send(buf)
        if self.tlog is not None:
            self.tlog.write(int(self.clock.unix_time_s() * 1e6), buf)

    def statustext(self, severity: int, text: str) -> None:
        self.send(self.enc.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    def send_message_by_id(self, msg_id: int, nav: telemetry.Nav | None = None) -> None:
        msg = telemetry.build(self.enc, msg_id, nav or self.nav())
        if msg is not None:
            self.send(msg)

    def after_ack(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` once the COMMAND_ACK of the command being handled has been sent."""
        self._after_ack.append(fn)

    # ----------------------------------------------------------------- receiving
    def handle(self, msg, source=None) -> None:
        """Process one received, well-formed message (from ``source``, a peer of the endpoint)."""
        try:
            self._handle(msg, source)
        except Exception:  # a message that breaks a handler is bad input, never a crash
            log.exception("sysid %d: error handling %s", self.sysid, msg.get_type())
            self.counter.count("malformed", f"{msg.get_type()} raised in its handler")

    def _handle(self, msg, source) -> None:
        ts = getattr(msg, "target_system", None)
        tc = getattr(msg, "target_component", None)
        other_system = ts is not None and ts not in (0, self.sysid)
        if other_system or (tc is not None and tc not in (0, COMPONENT_ID)):
            self.counter.count("other_target", f"{msg.get_type()} for {ts}/{tc}")
            if source is not None:
                self.endpoint.forward(msg.get_msgbuf(), source)
            return
        handler = _HANDLERS.get(msg.get_msgId())
        if handler is not None:
            handler(self, msg)

    def _on_command(self, msg, cmd: commands.Command) -> None:
        result = commands.execute(self, cmd)
        if result == commands.UNSUPPORTED:
            self.counter.count("unsupported_command", f"command {cmd.command}")
        elif result == commands.DENIED:
            self.counter.count("bad_command", f"command {cmd.command} with invalid parameters")
        self.send(self.enc.command_ack_encode(cmd.command, result, 0, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent()))
        pending, self._after_ack = self._after_ack, []
        for fn in pending:
            fn()

    def _on_command_long(self, msg) -> None:
        self._on_command(msg, commands.Command.from_long(msg))

    def _on_command_int(self, msg) -> None:
        self._on_command(msg, commands.Command.from_int(msg))

    def _on_set_mode(self, msg) -> None:
        # ArduPilot answers the SET_MODE message with a COMMAND_ACK for MAV_CMD_DO_SET_MODE
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = commands.DENIED
            self.counter.count("bad_command", "SET_MODE without CUSTOM_MODE_ENABLED")
        else:
            result = commands.ACCEPTED if self.flight.set_mode(msg.custom_mode, "GCS message") else commands.FAILED
        self.send(self.enc.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, result, 0, 0,
                                              msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_setup_signing(self, msg) -> None:
        """As ArduPilot: a key (all zeros: none) from now on required on input and put on output.
        Kept in the key store when there is one (ArduPilot keeps it in its storage), else for the
        life of the process. A start time the signature's 48-bit timestamp cannot carry is
        refused, the signing unchanged."""
        if msg.initial_timestamp > SIGNING_TIMESTAMP_MAX:
            self.counter.count("bad_command", f"SETUP_SIGNING initial_timestamp {msg.initial_timestamp} beyond 48 bits")
            return
        key = bytes(msg.secret_key)
        signing = SigningConfig(key) if any(key) else None
        store = self.config.signing_key_store
        if store is not None:
            if signing is not None:
                write_key_file(store, key)
            else:
                Path(store).unlink(missing_ok=True)
        self.endpoint.set_signing(signing, msg.initial_timestamp)
        self.enc.signing.secret_key = key if signing is not None else None
        self.enc.signing.sign_outgoing = signing is not None
        if signing is not None:
            self.enc.signing.timestamp = max(msg.initial_timestamp, signing_timestamp_now())
        log.info("sysid %d: signing %s by SETUP_SIGNING", self.sysid, "on" if signing is not None else "off")

    def _on_request_data_stream(self, msg) -> None:
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        self.streams.set_group_rate(msg.req_stream_id, rate, self.clock.sim_s)

    def _on_set_attitude_target(self, msg) -> None:
        w, x, y, z = msg.q
        norm = math.sqrt(w * w + x * x + y * y + z * z) if all(map(math.isfinite, msg.q)) else math.nan
        if not 0.5 < norm < 1.5:
            self.counter.count("bad_setpoint", f"SET_ATTITUDE_TARGET quaternion {list(msg.q)}")
            return
        if not self.flight.in_guided():
            log.debug("sysid %d: SET_ATTITUDE_TARGET ignored outside GUIDED", self.sysid)
            return
        if not takes_roll(msg.type_mask):
            return
        w, x, y, z = (v / norm for v in msg.q)
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        self.flight.guided_bank(roll)


def takes_roll(type_mask: int) -> bool:
    """ArduPlane takes the roll of SET_ATTITUDE_TARGET's q (and holds it) unless the mask says to
    ignore both the body roll rate and the attitude (198, the agent's mask, is roll only). Pitch,
    yaw and throttle, which it may take too, are not modelled."""
    ignored = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    return type_mask & ignored != ignored


_HANDLERS: dict[int, Callable[[Vehicle, object], None]] = {
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG: Vehicle._on_command_long,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT: Vehicle._on_command_int,
    mavlink.MAVLINK_MSG_ID_SET_MODE: Vehicle._on_set_mode,
    mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: Vehicle._on_request_data_stream,
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: Vehicle._on_set_attitude_target,
    mavlink.MAVLINK_MSG_ID_SETUP_SIGNING: Vehicle._on_setup_signing,
    **services.HANDLERS,
}
