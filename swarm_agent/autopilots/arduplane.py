"""ArduPlane: what the agent relies on, defined once (docs/mavlink.md, "ArduPlane").

* GUIDED is the mode in which it takes the agent's setpoints: SET_ATTITUDE_TARGET (roll only,
  with ``ATTITUDE_TYPE_MASK``) and GUIDED_CHANGE_SPEED / ALTITUDE, each ignored or refused
  (FAILED) in every other mode. Its GUIDED_CHANGE_HEADING is not used: it never lapses and
  latches until another mode is entered (docs/mavlink.md, "Heading holds").
* It forgets the guided airspeed and altitude at every mode change (back to its cruise
  airspeed), so they are asked for at every engagement, not once.
* Its HEARTBEAT's ``custom_mode`` is the mode; ``base_mode``'s safety bit says armed.
* Its bank is limited by ROLL_LIMIT_DEG, which ``[agent] bank_limit_deg`` must not exceed.
* When SET_ATTITUDE_TARGET stops it lets the last one lapse after ``SETPOINT_LAPSE_S`` of its
  own time and loiters with radius WP_LOITER_RAD (negative: counter-clockwise) (docs/mavlink.md).

Mode numbers are ArduPlane's ``custom_mode`` values, named as ground stations show them
(pymavlink's ``mode_mapping_apm``, which MAVProxy uses).
"""

from __future__ import annotations

import math

from swarm_agent.transport.mavlink_link import AutopilotLink

from pymavlink import mavutil  # noqa: E402  (after the link, which selects MAVLink 2)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from swarm_agent.autopilots.base import AutopilotStatus, CommandRequest, Envelope, SetpointLoss  # noqa: E402
from swarm_agent.core.frames import horizontal_to_geodetic  # noqa: E402
from swarm_agent.core.missions import MissionItem  # noqa: E402
from swarm_agent.messages import Setpoint  # noqa: E402

MODE_NAMES: dict[int, str] = dict(mavutil.mode_mapping_apm)  # custom_mode -> name
MODE_NUMBERS: dict[str, int] = {name: number for number, name in MODE_NAMES.items()}  # name -> custom_mode
GUIDED = MODE_NUMBERS["GUIDED"]

# SET_ATTITUDE_TARGET: ignore attitude, throttle, body pitch and yaw rate -> ArduPlane takes the roll.
ATTITUDE_TYPE_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
)
GUIDED_REQUEST = CommandRequest(mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED),
                                label="GUIDED")
SETPOINT_LAPSE_S = 3.0  # SET_ATTITUDE_TARGET's override lapses this long after the last one
ROLL_RESPONSE_S = 0.3  # then the roll leaves the setpoint after its dead time (measured 3.14-3.24 s in all)
LOITER_RADIUS_EXCESS_M = 15.0  # flown beyond |WP_LOITER_RAD|: measured 92.4 m at 80, 158.2 at 150, 306.8 at 300
LOITER_RADIUS_PARAM = "WP_LOITER_RAD"
GCS_FAILSAFE_PARAMS = ("FS_GCS_ENABL", "FS_LONG_ACTN")  # on, and its action (0: continue, in GUIDED)
ENVELOPE_PARAMS = (("bank_limit_deg", "ROLL_LIMIT_DEG"), ("airspeed_min_m_s", "AIRSPEED_MIN"),
                   ("airspeed_max_m_s", "AIRSPEED_MAX"), ("stall_prevention", "STALL_PREVENTION"))
SPEED_TYPE_AIRSPEED = 0  # GUIDED_CHANGE_SPEED param1


def mode_name(custom_mode: int) -> str:
    """The mode's name, or ``MODE<n>`` for a number ArduPlane does not define."""
    return MODE_NAMES.get(custom_mode, f"MODE{custom_mode}")


def heartbeat_status(heartbeat) -> AutopilotStatus:
    return AutopilotStatus(mode_name(heartbeat.custom_mode), heartbeat.custom_mode == GUIDED,
                           bool(heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))


def speed_and_altitude_requests(airspeed_m_s: float, altitude_amsl_m: float) -> tuple[CommandRequest, ...]:
    """GUIDED_CHANGE_SPEED (airspeed) and GUIDED_CHANGE_ALTITUDE (above mean sea level), as
    COMMAND_INT in a global frame (a non-zero param3 would be a climb rate)."""
    return (
        CommandRequest(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, (SPEED_TYPE_AIRSPEED, airspeed_m_s, 0),
                       frame=mavlink.MAV_FRAME_GLOBAL),
        CommandRequest(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0, 0, 0, altitude_amsl_m),
                       frame=mavlink.MAV_FRAME_GLOBAL),
    )


def reposition_request(lat_deg: float, lon_deg: float, altitude_amsl_m: float) -> CommandRequest:
    """DO_REPOSITION as COMMAND_INT in MAV_FRAME_GLOBAL: p1 = -1 (speed unchanged), p2 = 0 (no
    mode change: refused outside GUIDED), p3 = 0 (WP_LOITER_RAD), p4 = 0 (clockwise unless
    WP_LOITER_RAD says otherwise). In GUIDED it moves the target point and leaves a roll stream
    alone (measured on 4.6.3)."""
    return CommandRequest(mavlink.MAV_CMD_DO_REPOSITION,
                          (-1, 0, 0, 0, round(lat_deg * 1e7), round(lon_deg * 1e7), altitude_amsl_m),
                          frame=mavlink.MAV_FRAME_GLOBAL)


def attitude_target(setpoint: Setpoint, system_id: int):
    """SET_ATTITUDE_TARGET: a pure roll of the bank, q = (cos b/2, sin b/2, 0, 0); time_boot_ms
    is the agent's own milliseconds (mod 2^32)."""
    half = 0.5 * setpoint.bank_rad
    return mavlink.MAVLink_set_attitude_target_message(
        setpoint.agent_time_ms & 0xFFFFFFFF, system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, ATTITUDE_TYPE_MASK,
        [math.cos(half), math.sin(half), 0.0, 0.0], 0.0, 0.0, 0.0, 0.0,
    )


class ArduPlane(AutopilotLink):
    """ArduPlane in GUIDED, over one MAVLink connection (the agent's ``Autopilot``)."""

    def heartbeat_status(self, heartbeat) -> AutopilotStatus:
        return heartbeat_status(heartbeat)

    def setpoint_message(self, setpoint: Setpoint):
        return attitude_target(setpoint, self.settings.system_id)

    def engage_guided(self) -> None:
        self.require((GUIDED_REQUEST,))
        # accepted: in GUIDED now, not only from the next (1 Hz) heartbeat on
        self.status = AutopilotStatus("GUIDED", True, self.armed)

    def setpoint_loss(self) -> SetpointLoss:
        """The lapse and the loiter ArduPlane 4.6.3 flies, and whether its GCS failsafe would fly
        it elsewhere (docs/mavlink.md, "When the agent stops", "The autopilot's own reaction")."""
        enabled, action = (self.read_parameter(name) for name in GCS_FAILSAFE_PARAMS)
        elsewhere = ""
        if enabled != 0 and action != 0:
            elsewhere = (f"FS_GCS_ENABL = {enabled:g} with FS_LONG_ACTN = {action:g}: losing the ground station "
                         "takes the aircraft out of GUIDED, away from its loiter point (FS_LONG_ACTN = 0 keeps it)")
        return SetpointLoss(SETPOINT_LAPSE_S + ROLL_RESPONSE_S,
                            abs(self.read_parameter(LOITER_RADIUS_PARAM)) + LOITER_RADIUS_EXCESS_M, elsewhere)

    def envelope(self) -> Envelope:
        """ROLL_LIMIT_DEG, AIRSPEED_MIN / MAX and STALL_PREVENTION."""
        values = {field: self.read_parameter(name) for field, name in ENVELOPE_PARAMS}
        return Envelope(values["bank_limit_deg"], values["airspeed_min_m_s"], values["airspeed_max_m_s"],
                        values["stall_prevention"] != 0, ENVELOPE_PARAMS)

    def speed_and_altitude_requests(self, airspeed_m_s: float, altitude_m: float) -> tuple[CommandRequest, ...]:
        """Asked for at every engagement: ArduPlane forgets both at every mode change (its
        guided targets are reset on entering any mode)."""
        return speed_and_altitude_requests(airspeed_m_s, self.origin.alt_m + altitude_m)

    def guided_target_requests(self, position_m: tuple[float, float], altitude_m: float) -> tuple[CommandRequest, ...]:
        """At the altitude GUIDED holds (``speed_and_altitude_requests``), over the point whose
        East and North at the origin's altitude are ``position_m``: the point ArduPlane reports
        back (its next_WP_loc, latitude and longitude as sent) comes back as ``position_m``
        (``mavlink_codec.guided_target``), however far from the origin and whatever altitude
        it reports. (The ENU point at up = altitude_m lies d^2/2R higher, +25 m at 18 km, and its
        latitude and longitude, read back at the origin's altitude, lie beyond MATCH_M of
        loiter_point.py from about 22 km out at 100 m and 8 km at 400 m: every reposition after
        the first would read as someone else's.)"""
        alt = self.origin.alt_m + altitude_m
        lat, lon = horizontal_to_geodetic(position_m[0], position_m[1], self.origin.alt_m, self.origin)
        return (reposition_request(float(lat), float(lon), alt),)

    def mission(self) -> list[MissionItem]:
        """The mission after item 0, which ArduPlane always holds and serves as home (measured on
        4.6.3: an upload's item 0 is discarded, a download's is the home position)."""
        return self.download_mission()[1:]

    def hold_speed_and_altitude(self, airspeed_m_s: float, altitude_m: float) -> None:
        self.require(self.speed_and_altitude_requests(airspeed_m_s, altitude_m))
