"""Flight modes and guidance: the mode, arming, what each mode flies, GUIDED setpoints and their timeout.

The mode chooses the flight model's guidance: GUIDED, LOITER and CIRCLE orbit where the aircraft
is, RTL and AUTO (no mission) orbit home, the other modes fly wings level. As the firmware's,
GUIDED keeps a target point (``guided_point_en``): where GUIDED was entered, moved by a
DO_REPOSITION or a ground station's go-to, whose latitude and longitude it reports as sent
(``target_point_deg``, the firmware's next_WP_loc). A bank or heading setpoint replaces the orbit; a
reposition while bank setpoints stream moves the point and leaves the bank alone; when bank
setpoints stop for ``SIM_GUIDED_TMO`` simulated seconds the aircraft, still in GUIDED and
without a word, flies back to the target point and loiters there. A heading
(GUIDED_CHANGE_HEADING) never lapses and latches: lapsed bank setpoints return to it, a
reposition is accepted but ignored while it holds, and only a change to another mode ends it.
As ArduPlane, every mode change forgets the guided speed and altitude (cruise airspeed, the
altitude it is at). Mode numbers are ArduPlane's (``swarm_agent.autopilots.arduplane``).

A ground start (``VehicleConfig.ground_start``) begins as the firmware's SITL does: on the
ground at home, disarmed, in MANUAL; a GPS fix (and UTC in SYSTEM_TIME) at 10 s, the EKF ready at
21 s and the pre-arm checks passed at 23 s of simulated time (ArduPlane 4.6.3, measured); arming
is refused before that. Armed in TAKEOFF it climbs out straight ahead to TKOFF_ALT above home,
then loiters there.
"""

from __future__ import annotations

import logging
import math
import random
from collections.abc import Callable
from dataclasses import replace

from sim_bridge.sitl import model
from sim_bridge.sitl.clock import SimClock
from sim_bridge.sitl.config import VehicleConfig
from sim_bridge.sitl.parameters import ParamTable
from sim_bridge.sitl.transport import mavlink
from swarm_agent.autopilots import arduplane
from swarm_agent.core.frames import enu_to_geodetic, geodetic_to_enu

log = logging.getLogger("sitl.vehicle")

_MODE = arduplane.MODE_NUMBERS
MANUAL = _MODE["MANUAL"]
SUPPORTED_MODES = {_MODE[name] for name in ("MANUAL", "CIRCLE", "STABILIZE", "FBWA", "FBWB", "CRUISE",
                                            "AUTO", "RTL", "LOITER", "TAKEOFF", "GUIDED")}
#: Modes in which HEARTBEAT says GUIDED_ENABLED; and the one without STABILIZE_ENABLED.
GUIDED_LIKE = {_MODE[name] for name in ("AUTO", "RTL", "LOITER", "GUIDED", "CIRCLE", "TAKEOFF")}
MANUAL_LIKE = {MANUAL}
_ORBIT_HERE = {_MODE[name] for name in ("GUIDED", "LOITER", "CIRCLE")}
TAKEOFF = _MODE["TAKEOFF"]
GPS_FIX_S, EKF_READY_S, PREARM_READY_S = 10.0, 21.0, 23.0  # a ground start's, since boot
TAKEOFF_DONE_FRACTION = 0.95  # of TKOFF_ALT: the climb-out ends, the loiter begins
_ORBIT_HOME = {_MODE[name] for name in ("RTL", "AUTO")}


class Flight:
    """The aircraft as its autopilot flies it: true state, mode, arming and guidance.

    ``notify(severity, text)`` tells the ground station (STATUSTEXT) what it did of its own accord.
    """

    def __init__(self, config: VehicleConfig, params: ParamTable, clock: SimClock,
                 notify: Callable[[int, str], None]) -> None:
        self.config = config
        self.params = params
        self.clock = clock
        self.sysid = config.sysid
        self._notify = notify
        self.mparams = self._model_params()
        self.turbulence = model.Turbulence(random.Random(config.sysid))  # the same gusts run after run
        self.mode = config.initial_mode if config.initial_mode in SUPPORTED_MODES else MANUAL
        self.armed = config.armed
        self.setpoint_time_s: float | None = None
        self.heading_hold: model.HeadingHold | None = None  # latched until another mode is entered
        self.on_ground = config.ground_start
        self._climbing_out = False  # taken off in TAKEOFF, TKOFF_ALT not reached yet
        alt = config.home.alt_m + (0.0 if config.ground_start else config.start_alt_rel_m)
        self._home_en = self.en_of(config.home.lat_deg, config.home.lon_deg, config.home.alt_m)
        east, north = self._home_en if config.ground_start else (config.start_east_m, config.start_north_m)
        self.state = model.AircraftState(
            t_s=clock.sim_s, east_m=east, north_m=north, alt_m=alt,
            heading_rad=math.radians(config.start_heading_deg) % (2 * math.pi),
            airspeed_m_s=0.0 if config.ground_start else config.airspeed_m_s,
            target_airspeed_m_s=config.airspeed_m_s, target_alt_m=alt)
        self._enter_mode_guidance()

    # ----------------------------------------------------------------- parameters
    def _model_params(self) -> model.ModelParams:
        p = self.params
        spd, frm = p.value("SIM_WIND_SPD"), math.radians(p.value("SIM_WIND_DIR"))
        return model.ModelParams(roll_limit_rad=math.radians(p.value("ROLL_LIMIT_DEG")),
                                 roll_tc_s=p.value("SIM_ROLL_TC"), roll_delay_s=p.value("SIM_ROLL_DELAY"),
                                 turn_efficiency=p.value("SIM_TURN_EFF"),
                                 wind_east_m_s=-spd * math.sin(frm), wind_north_m_s=-spd * math.cos(frm))

    def param_changed(self, name: str, value: float) -> None:
        self.mparams = self._model_params()
        if name == "AIRSPEED_CRUISE":
            self.set_target_airspeed(value)

    def airspeed_range(self) -> tuple[float, float]:
        return self.params.value("AIRSPEED_MIN"), self.params.value("AIRSPEED_MAX")

    # ----------------------------------------------------------------- modes
    def in_guided(self) -> bool:
        return self.mode == arduplane.GUIDED

    def set_mode(self, mode: int, reason: str) -> bool:
        if mode not in SUPPORTED_MODES:
            return False
        if mode == self.mode:
            return True
        log.info("sysid %d: mode %s -> %s (%s)", self.sysid, arduplane.mode_name(self.mode),
                 arduplane.mode_name(mode), reason)
        self.mode = mode
        self.heading_hold = None
        self._enter_mode_guidance()
        # ArduPlane forgets the guided speed and altitude targets on entering any mode: cruise
        # airspeed, and the altitude it is at
        self.set_target_airspeed(self.params.value("AIRSPEED_CRUISE"))
        self.set_target_alt(self.state.alt_m)
        return True

    def _since_boot_at_least(self, seconds: float) -> bool:
        return not self.config.ground_start or self.clock.sim_s >= seconds

    def gps_fix(self) -> bool:
        return self._since_boot_at_least(GPS_FIX_S)

    def ekf_ready(self) -> bool:
        return self._since_boot_at_least(EKF_READY_S)

    def prearm_ok(self) -> bool:
        return self._since_boot_at_least(PREARM_READY_S)

    def set_armed(self, armed: bool) -> bool:
        """Arm or disarm; arming is refused (False) until the pre-arm checks pass."""
        if armed and not self.armed and not self.prearm_ok():
            self._notify(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: waiting for GPS and EKF")
            return False
        if armed != self.armed:
            log.info("sysid %d: %s", self.sysid, "armed" if armed else "disarmed")
            self._notify(mavlink.MAV_SEVERITY_INFO, "Throttle armed" if armed else "Throttle disarmed")
        self.armed = armed
        return True

    def _enter_mode_guidance(self) -> None:
        self.setpoint_time_s = None
        s = self.state
        self.guided_point_en = (s.east_m, s.north_m)
        self.guided_point_deg: tuple[float, float] | None = None  # a reposition's latitude and longitude, as sent
        self.guided_radius_m: float | None = None  # WP_LOITER_RAD
        if self.mode in _ORBIT_HERE:
            guidance = self._orbit(s.east_m, s.north_m)  # ArduPlane loiters where it is
        elif self.mode in _ORBIT_HOME:
            guidance = self._orbit(*self._home_en)  # no mission: circle home
        else:
            guidance = model.WingsLevel()
        self.state = replace(s, guidance=guidance)

    def _orbit(self, east_m: float, north_m: float, radius_m: float | None = None) -> model.Orbit:
        r = self.params.value("WP_LOITER_RAD") if radius_m is None else radius_m
        airspeed = max(self.state.airspeed_m_s, self.state.target_airspeed_m_s)
        return model.Orbit(east_m, north_m, model.orbit_radius_m(r, airspeed, self.mparams.roll_limit_rad,
                                                                     self.mparams.turn_efficiency),
                           clockwise=r >= 0)

    # ----------------------------------------------------------------- guidance
    def guided_heading(self, heading_rad: float, lat_accel_m_s2: float, use_course: bool) -> None:
        self.heading_hold = model.HeadingHold(heading_rad, lat_accel_m_s2, use_course)
        self.state = replace(self.state, guidance=self.heading_hold)
        self.setpoint_time_s = None  # never lapses

    def guided_bank(self, bank_rad: float) -> None:
        self._guided_setpoint(model.BankHold(bank_rad))

    def _guided_setpoint(self, guidance) -> None:
        self.state = replace(self.state, guidance=guidance)
        self.setpoint_time_s = self.clock.sim_s

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float | None, radius_m: float | None) -> None:
        """Move the GUIDED target point (entering GUIDED first if need be); a bank stream goes on."""
        self.set_mode(arduplane.GUIDED, "reposition")
        if self.heading_hold is not None:
            return  # accepted, ignored: the latched heading holds
        self.guided_point_en = self.en_of(lat_deg, lon_deg, self.state.alt_m)
        self.guided_point_deg = (lat_deg, lon_deg)
        self.guided_radius_m = radius_m
        if self.setpoint_time_s is None:  # no bank stream to leave alone: off to the point now
            self.state = replace(self.state, guidance=self._orbit(*self.guided_point_en, radius_m))
        if alt_m is not None:
            self.set_target_alt(alt_m)

    def target_point_deg(self) -> tuple[float, float] | None:
        """The target point's latitude and longitude as the autopilot reports them: a
        reposition's as it sent them (ArduPlane keeps them in next_WP_loc), else where
        ``target_point_en`` is at the target altitude."""
        target_en = self.target_point_en()
        if target_en is None:
            return None
        if self.mode not in _ORBIT_HOME and self.guided_point_deg is not None:
            return self.guided_point_deg
        origin = self.config.frame_origin
        lat, lon, _ = enu_to_geodetic(target_en[0], target_en[1], self.state.target_alt_m - origin.alt_m, origin)
        return float(lat), float(lon)

    def target_point_en(self) -> tuple[float, float] | None:
        """What the autopilot flies to (its next_WP_loc): home in RTL and AUTO (no mission), the
        target point otherwise; None in MANUAL, where ArduPlane reports none."""
        if self.mode == MANUAL:
            return None
        return self._home_en if self.mode in _ORBIT_HOME else self.guided_point_en

    def set_target_airspeed(self, airspeed_m_s: float) -> None:
        self.state = replace(self.state, target_airspeed_m_s=airspeed_m_s)

    def set_target_alt(self, alt_amsl_m: float, climb_rate_m_s: float = 0.0) -> None:
        self.state = replace(self.state, target_alt_m=alt_amsl_m, climb_limit_m_s=climb_rate_m_s)

    def en_of(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float]:
        e, n, _ = geodetic_to_enu(lat_deg, lon_deg, alt_m, self.config.frame_origin)
        return float(e), float(n)

    # ----------------------------------------------------------------- simulation
    def step(self) -> None:
        """One physics step at the clock's current time, after the GUIDED setpoint timeout."""
        if self.on_ground and not self._take_off():
            self.state = replace(self.state, t_s=self.state.t_s + self.clock.dt_s)
            return
        if self.mode == TAKEOFF and self._climbing_out and self.state.alt_m >= self._takeoff_done_alt_m():
            self._climbing_out = False
            self.state = replace(self.state, guidance=self._orbit(self.state.east_m, self.state.north_m))
            self._notify(mavlink.MAV_SEVERITY_INFO, "Takeoff complete")
        tmo = self.params.value("SIM_GUIDED_TMO")
        if (self.in_guided() and self.setpoint_time_s is not None and tmo > 0.0
                and self.clock.sim_s - self.setpoint_time_s > tmo):
            self._setpoint_lapsed()
        gust = self.turbulence.gust_en_m_s(self.params.value("SIM_WIND_TURB"), self.clock.dt_s)
        self.state = model.step(self.state, self.mparams, self.clock.dt_s, gust)

    def _takeoff_done_alt_m(self) -> float:
        return self.config.home.alt_m + TAKEOFF_DONE_FRACTION * self.params.value("TKOFF_ALT")

    def _take_off(self) -> bool:
        """Leave the ground if armed in TAKEOFF: cruise airspeed, straight ahead, up to TKOFF_ALT."""
        if not (self.armed and self.mode == TAKEOFF):
            return False
        self.on_ground = False
        self._climbing_out = True
        cruise = self.params.value("AIRSPEED_CRUISE")
        self.state = replace(self.state, airspeed_m_s=cruise, target_airspeed_m_s=cruise, guidance=model.WingsLevel(),
                             target_alt_m=self.config.home.alt_m + self.params.value("TKOFF_ALT"))
        self._notify(mavlink.MAV_SEVERITY_INFO, "Takeoff started")
        return True

    def _setpoint_lapsed(self) -> None:
        """Still GUIDED, and silent as the firmware: back to the latched heading if one holds,
        otherwise back to the target point, to loiter there."""
        self.setpoint_time_s = None
        guidance = self.heading_hold or self._orbit(*self.guided_point_en, self.guided_radius_m)
        self.state = replace(self.state, guidance=guidance)
        log.info("sysid %d: GUIDED setpoints lapsed: %s", self.sysid,
                 "heading hold" if self.heading_hold else "to the target point")
