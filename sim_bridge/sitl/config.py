"""Configuration of one simulated aircraft (what the command line sets)."""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.sitl.model import ModelParams
from swarm_agent.autopilots import arduplane
from swarm_agent.config.scenario import IntruderSpec
from swarm_agent.core.frames import CMAC, GeoOrigin


def default_endpoint(instance: int) -> str:
    """ArduPilot SITL convention: instance I serves MAVLink on TCP 5760 + 10*I."""
    return f"tcpin:127.0.0.1:{5760 + 10 * instance}"


@dataclass(frozen=True)
class VehicleConfig:
    sysid: int = 1
    home: GeoOrigin = CMAC
    swarm_origin: GeoOrigin | None = None  # East/North frame origin; home when None
    start_east_m: float = 0.0  # initial position in the East/North frame
    start_north_m: float = 0.0
    start_alt_rel_m: float = 100.0  # above home
    start_heading_deg: float = 0.0  # clockwise from north
    airspeed_m_s: float = 20.0
    airspeed_min_m_s: float = 12.0
    airspeed_max_m_s: float = 30.0
    bank_limit_deg: float = 45.0
    roll_tc_s: float = ModelParams.roll_tc_s
    roll_delay_s: float = ModelParams.roll_delay_s
    turn_efficiency: float = ModelParams.turn_efficiency
    wind_speed_m_s: float = 0.0
    wind_from_deg: float = 0.0  # direction the wind blows from, clockwise from north
    wind_turbulence_m_s: float = 0.0  # SIM_WIND_TURB: the gusts' standard deviation (model.Turbulence)
    loiter_radius_m: float = 80.0  # ArduPlane WP_LOITER_RAD (plane.parm's); negative = counter-clockwise
    guided_timeout_s: float = 3.0  # 0 = never time out
    initial_mode: int = arduplane.MODE_NUMBERS["MANUAL"]  # ArduPlane custom_mode
    armed: bool = False
    ground_start: bool = False  # on the ground at home, disarmed, ready to arm after 23 s (flight.py)
    endpoint: str = default_endpoint(0)
    signing_key: bytes | None = None
    signing_key_store: str | None = None  # where SETUP_SIGNING's key is kept across restarts (the firmware's storage)
    tlog_path: str | None = None
    # (from, to, skew) each: simulated seconds between which the clock it reports (SYSTEM_TIME,
    # GPS) runs skew seconds off; GPS time faults
    clock_skews: tuple[tuple[float, float, float], ...] = ()
    traffic: tuple[IntruderSpec, ...] = ()  # aircraft outside the swarm, on the ADS-B list (adsb)

    def utc_skew_s(self, t_s: float) -> float:
        if not self.clock_skews:  # every message asks: most aircraft have none
            return 0.0
        return sum(skew for start, end, skew in self.clock_skews if start <= t_s < end)

    @property
    def frame_origin(self) -> GeoOrigin:
        return self.swarm_origin if self.swarm_origin is not None else self.home
