"""Ground truth from the real ArduPlane SITL: its own SIM_STATE, the simulator's true state (not
the EKF's estimate), read on the launcher's ground-station link and turned into the same
:class:`TruthState` our SITL publishes, so one recorder serves both autopilots.

SIM_STATE carries no timestamp. A sample is stamped with the ``time_boot_ms`` of the latest
ATTITUDE on the link (asked at the same rate, so due in the same pass of the autopilot's
scheduler: off by about one 20 ms loop of ArduPlane, 0.4 m at 22 m/s), put on the swarm time base
with SYSTEM_TIME's UTC (as the agent does, ``mavlink_codec.boot_to_swarm_s``), less the run's
epoch. Until the first SYSTEM_TIME with UTC there is no truth.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl.truth import TRUTH_RATE_HZ, TruthState
from swarm_agent.core.frames import GeoOrigin, geodetic_to_enu, heading_cw_from_north_to_phi, wrap_pi
from swarm_agent.transport.mavlink_codec import boot_to_swarm_s, euler_yaw_rate_of

#: What the truth reader asks on its link, Hz of autopilot time (None: the truth rate).
TRUTH_STREAMS: dict[int, float | None] = {
    mavlink.MAVLINK_MSG_ID_SIM_STATE: None,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: None,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}


def truth_from_sim_state(m, *, sysid: int, mode: int, armed: bool, sim_time_s: float, origin: GeoOrigin,
                         airspeed_m_s: float) -> TruthState:
    """One SIM_STATE as a :class:`TruthState` in the swarm's East-North frame about ``origin``.
    ``phi`` is the course (the direction of the true ground velocity), the unicycle heading of
    the controller; ``heading_cw_from_north_rad`` is the airframe's yaw."""
    lat, lon = m.lat_int * 1e-7, m.lon_int * 1e-7
    east, north, _ = geodetic_to_enu(lat, lon, m.alt, origin)
    yaw_rate = euler_yaw_rate_of(m.roll, m.pitch, m.ygyro, m.zgyro)
    course_phi = math.atan2(m.vn, m.ve) if math.hypot(m.vn, m.ve) > 0.1 else heading_cw_from_north_to_phi(m.yaw)
    return TruthState(
        sysid=sysid, mode=mode, armed=armed, sim_time_s=sim_time_s, lat_deg=lat, lon_deg=lon,
        east_m=float(east), north_m=float(north), alt_m=m.alt,
        heading_cw_from_north_rad=m.yaw % (2.0 * math.pi), phi_ccw_from_east_rad=float(wrap_pi(course_phi)),
        bank_rad=m.roll, airspeed_m_s=airspeed_m_s, groundspeed_m_s=math.hypot(m.vn, m.ve),
        vel_east_m_s=m.ve, vel_north_m_s=m.vn,
        yaw_rate_rad_s=math.nan if yaw_rate is None else yaw_rate,
    )


class TruthStamper:
    """Keeps what a SIM_STATE needs besides itself: mode, armed, boot time, UTC offset, airspeed."""

    def __init__(self, sysid: int, origin: GeoOrigin, epoch_unix_s: float) -> None:
        self.sysid, self.origin, self.epoch_unix_s = sysid, origin, epoch_unix_s
        self.mode = 0
        self.armed = False
        self.boot_ms: int | None = None
        self.boot_to_swarm: float | None = None
        self.airspeed_m_s = math.nan

    def on_message(self, m) -> TruthState | None:
        """The truth sample ``m`` makes, if it is a SIM_STATE that can be stamped."""
        if m.get_srcSystem() != self.sysid:
            return None
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
            self.mode = m.custom_mode
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "ATTITUDE":
            self.boot_ms = m.time_boot_ms
        elif kind == "SYSTEM_TIME":
            self.boot_to_swarm = boot_to_swarm_s(m)
        elif kind == "VFR_HUD":
            self.airspeed_m_s = m.airspeed
        elif kind == "SIM_STATE" and self.boot_ms is not None and self.boot_to_swarm is not None:
            sim_time_s = self.boot_ms / 1e3 + self.boot_to_swarm - self.epoch_unix_s
            return truth_from_sim_state(m, sysid=self.sysid, mode=self.mode, armed=self.armed,
                                        sim_time_s=sim_time_s, origin=self.origin, airspeed_m_s=self.airspeed_m_s)
        return None


class TruthReader:
    """A thread reading one aircraft's ground-station link, each truth sample to ``on_truth``."""

    def __init__(self, conn, stamper: TruthStamper, on_truth: Callable[[TruthState], None],
                 rate_hz: float = TRUTH_RATE_HZ) -> None:
        self.conn, self.stamper, self.on_truth, self.rate_hz = conn, stamper, on_truth, rate_hz
        self.statustexts: list[str] = []  # what the aircraft said while it was read
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"truth-{stamper.sysid}", daemon=True)

    def start(self) -> "TruthReader":
        for msg_id, hz in TRUTH_STREAMS.items():
            self.conn.mav.command_long_send(self.stamper.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1,
                                            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                            1e6 / (hz or self.rate_hz), 0, 0, 0, 0, 0)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.2)
            except OSError:  # the firmware went away: the run sees it from the process
                return
            if m is None or m.get_type() == "BAD_DATA":
                continue
            if m.get_type() == "STATUSTEXT":
                self.statustexts.append(m.text)
            truth = self.stamper.on_message(m)
            if truth is not None:
                self.on_truth(truth)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
