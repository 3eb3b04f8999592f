"""The MAVLink vehicle: an ArduPlane-like autopilot around the kinematic flight model.

Handles incoming messages (commands, parameters, mission, setpoints, time sync, MAVFTP),
keeps flight mode and arming state, chooses the model's guidance from the mode, and emits
telemetry on the simulated clock.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import replace

from sim_bridge.sitl import commands, model, streams
from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.parameters import Param, ParamTable
from sim_bridge.sitl.tlog import Tlog
from sim_bridge.sitl.transport import (Endpoint, RxStats, SigningConfig, StatsLog, mavlink,
                                      signing_timestamp_now)
from sim_bridge.sitl.truth import TruthState
from swarm_agent.core.frames import enu_to_geodetic, geodetic_to_enu, heading_cw_from_north_to_phi

log = logging.getLogger("sitl.vehicle")

COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
SUPPORTED_MODES = {
    mavlink.PLANE_MODE_MANUAL, mavlink.PLANE_MODE_CIRCLE, mavlink.PLANE_MODE_STABILIZE,
    mavlink.PLANE_MODE_FLY_BY_WIRE_A, mavlink.PLANE_MODE_FLY_BY_WIRE_B, mavlink.PLANE_MODE_CRUISE,
    mavlink.PLANE_MODE_AUTO, mavlink.PLANE_MODE_RTL, mavlink.PLANE_MODE_LOITER,
    mavlink.PLANE_MODE_TAKEOFF, mavlink.PLANE_MODE_GUIDED,
}
MIN_AIRSPEED_M_S = 0.5
_GUIDED_LIKE = {mavlink.PLANE_MODE_AUTO, mavlink.PLANE_MODE_RTL, mavlink.PLANE_MODE_LOITER,
                mavlink.PLANE_MODE_GUIDED, mavlink.PLANE_MODE_CIRCLE, mavlink.PLANE_MODE_TAKEOFF}
_MANUAL_LIKE = {mavlink.PLANE_MODE_MANUAL}
_FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
_CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
_FTP_NAK = 129
_FTP_OPEN_FILE_RO = 4
_FTP_ERR_FILE_NOT_FOUND = 10
_FTP_ERR_UNKNOWN_COMMAND = 7
_STATS_REPORT_PERIOD_S = 10.0

STAT_PARAMS = {  # parameter name -> RxStats field
    "STAT_RX_OK": "frames_ok", "STAT_RX_GARBAGE": "garbage_bytes", "STAT_RX_BADCRC": "bad_crc",
    "STAT_RX_BADSIG": "bad_signature", "STAT_RX_MALFORM": "malformed", "STAT_RX_TRUNC": "truncated",
    "STAT_RX_UNKNOWN": "unknown_msg", "STAT_RX_OTHERTGT": "other_target",
    "STAT_CMD_BAD": "bad_command", "STAT_CMD_UNSUP": "unsupported_command",
    "STAT_SP_BAD": "bad_setpoint", "STAT_PARAM_BAD": "bad_param",
}


class Vehicle:
    """One simulated ArduPlane behind one MAVLink endpoint."""

    def __init__(self, config: VehicleConfig, clock: SimClock, speedup: float = 1.0) -> None:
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
        self.tlog = Tlog(config.tlog_path) if config.tlog_path else None
        self.streams = streams.StreamScheduler(streams.phase_for_sysid(self.sysid))
        self.params = self._make_params(speedup)
        self.mparams = self._model_params()
        self.mode = config.initial_mode if config.initial_mode in SUPPORTED_MODES else mavlink.PLANE_MODE_MANUAL
        self.armed = config.armed
        self.failsafe = False
        self.setpoint_time_s: float | None = None
        self._after_ack: list[Callable[[], None]] = []
        self._last_stats_total = 0
        self._next_stats_report_s = _STATS_REPORT_PERIOD_S
        self.state = model.AircraftState(
            t_s=clock.sim_s, east_m=config.start_east_m, north_m=config.start_north_m,
            alt_m=config.home.alt_m + config.start_alt_rel_m,
            heading_rad=math.radians(config.start_heading_deg) % (2 * math.pi),
            airspeed_m_s=config.airspeed_m_s, target_airspeed_m_s=config.airspeed_m_s,
            target_alt_m=config.home.alt_m + config.start_alt_rel_m)
        self._home_en = self._en_of(config.home.lat_deg, config.home.lon_deg, config.home.alt_m)
        self._enter_mode_guidance()

    # ----------------------------------------------------------------- parameters
    def _make_params(self, speedup: float) -> ParamTable:
        c = self.config
        t = ParamTable()
        t.add(Param("SYSID_THISMAV", c.sysid, is_int=True, getter=lambda: self.sysid))
        t.add(Param("ROLL_LIMIT_DEG", c.bank_limit_deg, 5.0, 85.0))
        # The kinematic model also flies the paper's 1.5-2 m/s vehicles: speeds down to 0.5 m/s.
        t.add(Param("AIRSPEED_CRUISE", c.airspeed_m_s, MIN_AIRSPEED_M_S, 100.0))
        t.add(Param("AIRSPEED_MIN", c.airspeed_min_m_s, MIN_AIRSPEED_M_S, 100.0))
        t.add(Param("AIRSPEED_MAX", c.airspeed_max_m_s, MIN_AIRSPEED_M_S, 100.0))
        t.add(Param("WP_LOITER_RAD", c.loiter_radius_m, -5000.0, 5000.0))
        t.add(Param("SIM_ROLL_TC", c.roll_tc_s, 0.0, 5.0))
        t.add(Param("SIM_WIND_SPD", c.wind_speed_m_s, 0.0, 50.0))
        t.add(Param("SIM_WIND_DIR", c.wind_from_deg, -360.0, 360.0))
        t.add(Param("SIM_GUIDED_TMO", c.guided_timeout_s, 0.0, 600.0))
        t.add(Param("SIM_SPEEDUP", speedup, getter=lambda: self.clock.speedup))
        for name, fld in STAT_PARAMS.items():
            t.add(Param(name, 0, is_int=True, getter=lambda f=fld: getattr(self.stats, f)))
        t.add(Param("STAT_RX_DROPPED", 0, is_int=True, getter=self.stats.total_dropped))
        t.on_change = self._param_changed
        return t

    def _model_params(self) -> model.ModelParams:
        p = self.params
        spd, frm = p.value("SIM_WIND_SPD"), math.radians(p.value("SIM_WIND_DIR"))
        return model.ModelParams(roll_limit_rad=math.radians(p.value("ROLL_LIMIT_DEG")),
                                 roll_tc_s=p.value("SIM_ROLL_TC"),
                                 wind_east_m_s=-spd * math.sin(frm), wind_north_m_s=-spd * math.cos(frm))

    def _param_changed(self, name: str, value: float) -> None:
        log.info("sysid %d: parameter %s = %g", self.sysid, name, value)
        self.mparams = self._model_params()
        if name == "AIRSPEED_CRUISE":
            self.set_target_airspeed(value)

    def airspeed_range(self) -> tuple[float, float]:
        return self.params.value("AIRSPEED_MIN"), self.params.value("AIRSPEED_MAX")

    # ----------------------------------------------------------------- modes and guidance
    def in_guided(self) -> bool:
        return self.mode == mavlink.PLANE_MODE_GUIDED

    def set_mode(self, mode: int, reason: str) -> bool:
        if mode not in SUPPORTED_MODES:
            return False
        self.failsafe = False
        if mode == self.mode:
            return True
        log.info("sysid %d: mode %s -> %s (%s)", self.sysid, _mode_name(self.mode), _mode_name(mode), reason)
        self.mode = mode
        self._enter_mode_guidance()
        # ArduPlane forgets the guided speed and altitude targets on entering any mode: cruise
        # airspeed, and the altitude it is at
        self.set_target_airspeed(self.params.value("AIRSPEED_CRUISE"))
        self.set_target_alt(self.state.alt_m)
        return True

    def _enter_mode_guidance(self) -> None:
        self.setpoint_time_s = None
        s = self.state
        if self.mode in (mavlink.PLANE_MODE_GUIDED, mavlink.PLANE_MODE_LOITER, mavlink.PLANE_MODE_CIRCLE):
            guidance = self._orbit(s.east_m, s.north_m)  # ArduPlane loiters where it is
        elif self.mode in (mavlink.PLANE_MODE_RTL, mavlink.PLANE_MODE_AUTO):
            guidance = self._orbit(*self._home_en)  # no mission: circle home
        else:
            guidance = model.WingsLevel()
        self.state = replace(s, guidance=guidance)

    def _orbit(self, east_m: float, north_m: float, radius_m: float | None = None) -> model.Orbit:
        r = self.params.value("WP_LOITER_RAD") if radius_m is None else radius_m
        tightest = 1.1 * model.min_turn_radius_m(self.mparams, max(self.state.airspeed_m_s,
                                                                   self.state.target_airspeed_m_s))
        return model.Orbit(east_m, north_m, max(abs(r), tightest), clockwise=r >= 0)

    def guided_heading(self, heading_rad: float, lat_accel_m_s2: float, use_course: bool) -> None:
        self._guided_setpoint(model.HeadingHold(heading_rad, lat_accel_m_s2, use_course))

    def guided_bank(self, bank_rad: float) -> None:
        self._guided_setpoint(model.BankHold(bank_rad))

    def _guided_setpoint(self, guidance) -> None:
        self.state = replace(self.state, guidance=guidance)
        self.setpoint_time_s = self.clock.sim_s

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float | None, radius_m: float | None) -> None:
        self.set_mode(mavlink.PLANE_MODE_GUIDED, "reposition")
        e, n = self._en_of(lat_deg, lon_deg, self.state.alt_m)
        self.state = replace(self.state, guidance=self._orbit(e, n, radius_m))
        self.setpoint_time_s = None  # a guided point holds until replaced
        if alt_m is not None:
            self.set_target_alt(alt_m)

    def set_target_airspeed(self, airspeed_m_s: float) -> None:
        self.state = replace(self.state, target_airspeed_m_s=airspeed_m_s)

    def set_target_alt(self, alt_amsl_m: float, climb_rate_m_s: float = 0.0) -> None:
        self.state = replace(self.state, target_alt_m=alt_amsl_m, climb_limit_m_s=climb_rate_m_s)

    def set_armed(self, armed: bool) -> None:
        if armed != self.armed:
            log.info("sysid %d: %s", self.sysid, "armed" if armed else "disarmed")
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Throttle armed" if armed else "Throttle disarmed")
        self.armed = armed

    # ----------------------------------------------------------------- simulation
    def next_output_s(self) -> float | None:
        """Simulated time the next telemetry message is due (None: no stream is on)."""
        due = self.streams.next_due_s
        return min(due.values()) if due else None

    def step(self) -> None:
        """One physics step at the clock's current time, then the telemetry that is due."""
        now = self.clock.sim_s
        tmo = self.params.value("SIM_GUIDED_TMO")
        if (self.in_guided() and self.setpoint_time_s is not None and tmo > 0.0
                and now - self.setpoint_time_s > tmo):
            self._setpoint_timeout(tmo)
        self.state = model.step(self.state, self.mparams, self.clock.dt_s)
        due = self.streams.due(now)
        if due:
            nav = self.nav()  # one state for every message of this step
            with self.endpoint.coalesced():
                for msg_id in due:
                    self.send_message_by_id(msg_id, nav)
        if now >= self._next_stats_report_s:
            self._next_stats_report_s = now + _STATS_REPORT_PERIOD_S
            self._report_stats()

    def _setpoint_timeout(self, tmo: float) -> None:
        self.set_mode(mavlink.PLANE_MODE_LOITER, "guided setpoint timeout")
        self.failsafe = True
        text = f"GUIDED setpoints lost {tmo:g}s: LOITER"
        log.warning("sysid %d: %s", self.sysid, text)
        self.statustext(mavlink.MAV_SEVERITY_WARNING, text)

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

    def _en_of(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float]:
        e, n, _ = geodetic_to_enu(lat_deg, lon_deg, alt_m, self.config.frame_origin)
        return float(e), float(n)

    def nav(self) -> streams.Nav:
        s, c, p = self.state, self.config, self.mparams
        origin = c.frame_origin
        lat, lon, _ = enu_to_geodetic(s.east_m, s.north_m, s.alt_m - origin.alt_m, origin)
        ve, vn = s.ground_velocity_en(p)
        if c.swarm_origin is None:
            x_n, y_e = s.north_m, s.east_m
        else:
            y_e, x_n, _ = geodetic_to_enu(lat, lon, s.alt_m, c.home)
        # stamped with the time of the state it reports: inside a step the state is already
        # integrated to the step's end while the clock still reads its start
        return streams.Nav(
            boot_ms=self.clock.boot_ms(s.t_s), unix_us=int(self.clock.unix_time_s(s.t_s) * 1e6),
            lat_deg=float(lat), lon_deg=float(lon), alt_amsl_m=s.alt_m, alt_rel_m=s.alt_m - c.home.alt_m,
            x_north_m=float(x_n), y_east_m=float(y_e), vel_north_m_s=vn, vel_east_m_s=ve,
            vel_down_m_s=-s.climb_m_s, heading_rad=s.heading_rad, course_rad=s.course_rad(p),
            bank_rad=s.bank_rad, roll_rate_rad_s=s.roll_rate_rad_s, yaw_rate_rad_s=s.yaw_rate_rad_s,
            airspeed_m_s=s.airspeed_m_s, groundspeed_m_s=math.hypot(ve, vn),
            home_lat_deg=c.home.lat_deg, home_lon_deg=c.home.lon_deg, home_alt_m=c.home.alt_m,
            armed=self.armed)

    def truth(self) -> TruthState:
        n, s = self.nav(), self.state
        return TruthState(
            sysid=self.sysid, mode=self.mode, armed=self.armed, sim_time_s=self.clock.sim_s,
            lat_deg=n.lat_deg, lon_deg=n.lon_deg, east_m=s.east_m, north_m=s.north_m,
            alt_m=s.alt_m, heading_cw_from_north_rad=s.heading_rad,
            phi_ccw_from_east_rad=float(heading_cw_from_north_to_phi(s.heading_rad)),
            bank_rad=s.bank_rad, airspeed_m_s=s.airspeed_m_s, groundspeed_m_s=n.groundspeed_m_s,
            vel_east_m_s=n.vel_east_m_s, vel_north_m_s=n.vel_north_m_s, yaw_rate_rad_s=s.yaw_rate_rad_s)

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

    def heartbeat(self):
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in _GUIDED_LIKE:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode not in _MANUAL_LIKE:
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = (mavlink.MAV_STATE_CRITICAL if self.failsafe
                  else mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)
        return self.enc.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                         base, self.mode, status)

    def can_send(self, msg_id: int) -> bool:
        return msg_id in streams._BUILDERS or msg_id in (mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                                                         mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def send_message_by_id(self, msg_id: int, nav: streams.Nav | None = None) -> None:
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self.send(self.heartbeat())
        elif msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send_autopilot_version()
        else:
            msg = streams.build(self.enc, msg_id, nav or self.nav())
            if msg is not None:
                self.send(msg)

    def send_home_position(self) -> None:
        self.send(streams.home_position(self.enc, self.nav()))

    def send_autopilot_version(self) -> None:
        self.send(self.enc.autopilot_version_encode(
            _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid))

    def after_ack(self, fn: Callable[[], None]) -> None:
        self._after_ack.append(fn)

    # ----------------------------------------------------------------- receiving
    def handle(self, msg) -> None:
        """Process one received, well-formed message."""
        try:
            self._handle(msg)
        except Exception:  # a message that breaks a handler is bad input, never a crash
            log.exception("sysid %d: error handling %s", self.sysid, msg.get_type())
            self.counter.count("malformed", f"{msg.get_type()} raised in its handler")

    def _handle(self, msg) -> None:
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.sysid):
            self.counter.count("other_target", f"{msg.get_type()} for system {ts}")
            return
        tc = getattr(msg, "target_component", None)
        if tc is not None and tc not in (0, COMPONENT_ID):
            self.counter.count("other_target", f"{msg.get_type()} for component {tc}")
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
            result = commands.ACCEPTED if self.set_mode(msg.custom_mode, "GCS message") else commands.FAILED
        self.send(self.enc.command_ack_encode(mavlink.MAV_CMD_DO_SET_MODE, result, 0, 0,
                                              msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_request_data_stream(self, msg) -> None:
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        self.streams.set_group_rate(msg.req_stream_id, rate, self.clock.sim_s)

    def _on_set_attitude_target(self, msg) -> None:
        w, x, y, z = msg.q
        norm = math.sqrt(w * w + x * x + y * y + z * z) if all(map(math.isfinite, msg.q)) else math.nan
        if not 0.5 < norm < 1.5:
            self.counter.count("bad_setpoint", f"SET_ATTITUDE_TARGET quaternion {list(msg.q)}")
            return
        if not self.in_guided():
            log.debug("sysid %d: SET_ATTITUDE_TARGET ignored outside GUIDED", self.sysid)
            return
        w, x, y, z = (v / norm for v in msg.q)
        # ArduPlane takes only the roll of q (whatever the ignore bits say) and holds it
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        self.guided_bank(roll)

    def _on_param_request_list(self, msg) -> None:
        for i in range(len(self.params)):
            self._send_param(i)

    def _on_param_request_read(self, msg) -> None:
        idx = msg.param_index if msg.param_index >= 0 else self.params.index_of(_param_name(msg.param_id))
        if idx is None or self.params.at(idx) is None:
            self.counter.count("bad_param", f"PARAM_REQUEST_READ {msg.param_id!r}/{msg.param_index}")
            return
        self._send_param(idx)

    def _on_param_set(self, msg) -> None:
        name = _param_name(msg.param_id)
        reason = self.params.set(name, float(msg.param_value))
        if reason is not None:
            self.counter.count("bad_param", f"PARAM_SET {name}={msg.param_value}: {reason}")
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET {name}: {reason}")
        idx = self.params.index_of(name)
        if idx is not None:
            self._send_param(idx)  # the PARAM_VALUE is the acknowledgement (old value if refused)

    def _send_param(self, idx: int) -> None:
        p = self.params.at(idx)
        self.send(self.enc.param_value_encode(p.name.encode(), p.current(), p.mav_type, len(self.params), idx))

    def _on_mission_request_list(self, msg) -> None:
        self.send(self.enc.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                msg.mission_type))

    def _mission_ack(self, msg, result: int) -> None:
        self.send(self.enc.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                              getattr(msg, "mission_type", 0)))

    def _on_mission_count(self, msg) -> None:
        self._mission_ack(msg, mavlink.MAV_MISSION_ACCEPTED if msg.count == 0 else mavlink.MAV_MISSION_NO_SPACE)

    def _on_mission_clear_all(self, msg) -> None:
        self._mission_ack(msg, mavlink.MAV_MISSION_ACCEPTED)

    def _on_mission_request(self, msg) -> None:
        self._mission_ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE)

    def _on_timesync(self, msg) -> None:
        if msg.tc1 == 0:
            self.send(self.enc.timesync_encode(int(self.clock.sim_s * 1e9), msg.ts1))

    def _on_file_transfer_protocol(self, msg) -> None:
        p = bytes(msg.payload)
        seq = (p[0] | (p[1] << 8)) if len(p) >= 2 else 0
        session, opcode = (p[2], p[3]) if len(p) >= 4 else (0, 0)
        error = _FTP_ERR_FILE_NOT_FOUND if opcode == _FTP_OPEN_FILE_RO else _FTP_ERR_UNKNOWN_COMMAND
        reply = bytes([(seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF, session, _FTP_NAK, 1, opcode, 0, 0,
                       0, 0, 0, 0, error])
        self.send(self.enc.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                         list(reply.ljust(251, b"\0"))))


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\0", 1)[0]


def _mode_name(mode: int) -> str:
    entry = mavlink.enums["PLANE_MODE"].get(mode)
    return entry.name.removeprefix("PLANE_MODE_") if entry else str(mode)


_HANDLERS = {
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG: Vehicle._on_command_long,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT: Vehicle._on_command_int,
    mavlink.MAVLINK_MSG_ID_SET_MODE: Vehicle._on_set_mode,
    mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: Vehicle._on_request_data_stream,
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: Vehicle._on_set_attitude_target,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: Vehicle._on_param_request_list,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: Vehicle._on_param_request_read,
    mavlink.MAVLINK_MSG_ID_PARAM_SET: Vehicle._on_param_set,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: Vehicle._on_mission_request_list,
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT: Vehicle._on_mission_count,
    mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: Vehicle._on_mission_clear_all,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST: Vehicle._on_mission_request,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT: Vehicle._on_mission_request,
    mavlink.MAVLINK_MSG_ID_TIMESYNC: Vehicle._on_timesync,
    mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: Vehicle._on_file_transfer_protocol,
}
