"""A swarm's real ArduPlane SITLs: one firmware process per aircraft, all brought up together
from the ground to GUIDED in the air, then flown by the agents while the launcher keeps their
ground-station links for ground truth.

Each aircraft's firmware gets its own instance (ports 5760 + 10·I), ``SYSID_THISMAV`` = the
vehicle id, home at the scenario's initial position facing the initial heading (at the swarm
origin's altitude), ``TKOFF_ALT`` = the agent's altitude, ``WP_LOITER_RAD`` from ``[sitl]``, and
SERIAL1 as the companion computer's MAVLink 2 port, where the agent connects. SERIAL0 is the
launcher's: bring-up (:func:`sim_bridge.firmware.process.bring_up`), then SIM_STATE truth
(:mod:`sim_bridge.firmware.truth`). The launcher is the aircraft's ground station: its HEARTBEAT
goes out twice a second of flight from the moment it connects, and the GCS failsafe is on with
the action operators are told to use in a swarm (FS_GCS_ENABL = 1, FS_LONG_ACTN = 0: continue;
docs/mavlink.md, "The autopilot's own reaction to a silent companion"). Losing the launcher
leaves every aircraft where its peers expect it.

Every instance boots with one ``--start-time``: the firmware's UTC is that time plus its own
simulated time, so that aircraft whose clocks started together share one swarm time base, as
GPS-timed aircraft do. The processes are started first and connected one after the other at
once (the firmware's clock starts when SERIAL0 is connected); measured here, two instances at
speed-up 5 stamped the same wall instant within 1 ms of UTC. The clocks are not locked after
that: an instance starved of CPU falls behind. :meth:`FirmwareFleet.clock_spread_s` says how far
apart they are.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import (
    BringUp,
    FirmwareError,
    FirmwareOptions,
    FirmwareSitl,
    Home,
    bring_up,
    free_instance,
)
from sim_bridge.firmware.truth import TruthReader, TruthStamper
from sim_bridge.sitl.truth import TruthState
from swarm_agent.autopilots.base import AutopilotError
from swarm_agent.config.scenario import Scenario
from swarm_agent.core.frames import enu_to_geodetic, phi_to_heading_cw_from_north
from swarm_agent.signing_setup import SigningSetup, give_key

VERSION_WAIT_S = 5.0  # wall seconds for AUTOPILOT_VERSION
GCS_HEARTBEAT_HZ = 2.0  # of flight: well inside FS_LONG_TIMEOUT's 5 s
GCS_FAILSAFE = {"FS_LONG_ACTN": 0, "FS_GCS_ENABL": 1}  # continue (in GUIDED); then on


class GroundStationHeartbeat:
    """The ground station's HEARTBEAT on one link, ``GCS_HEARTBEAT_HZ`` of flight at the speed-up,
    from a thread of its own (pymavlink sends while the link's reader reads)."""

    def __init__(self, conn, speedup: float) -> None:
        self.conn, self.period_s = conn, 1.0 / (GCS_HEARTBEAT_HZ * speedup)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-heartbeat", daemon=True)

    def start(self) -> "GroundStationHeartbeat":
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except OSError:  # the firmware went away: the run sees it from the process
                return
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


@dataclass(frozen=True)
class FirmwareVersion:
    """AUTOPILOT_VERSION: ``4.6.3``, its release type and the source's git hash."""

    version: str
    release_type: str
    git_hash: str

    @classmethod
    def from_message(cls, m) -> "FirmwareVersion":
        v = m.flight_sw_version
        kind = mavlink.enums["FIRMWARE_VERSION_TYPE"].get(v & 0xFF)
        git = bytes(m.flight_custom_version).rstrip(b"\0").decode("ascii", "replace")
        return cls(f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}",
                   kind.name.removeprefix("FIRMWARE_VERSION_TYPE_").lower() if kind else str(v & 0xFF), git)


class FleetBringUpFailed(FirmwareError):
    """An aircraft's firmware did not come up; the message names the vehicle and the step."""

    def __init__(self, vehicle_id: int, cause: BaseException) -> None:
        self.vehicle_id, self.cause = vehicle_id, cause
        super().__init__(f"vehicle {vehicle_id}: {cause}")


@dataclass
class FirmwareAircraft:
    vehicle_id: int
    sitl: FirmwareSitl
    conn: object = None  # the launcher's ground-station link (SERIAL0)
    bring_up: BringUp | None = None
    version: FirmwareVersion | None = None
    truth: TruthReader | None = None
    heartbeat: GroundStationHeartbeat | None = None

    @property
    def companion_url(self) -> str:
        return f"tcp:127.0.0.1:{self.sitl.options.companion_port}"

    @property
    def operator_url(self) -> str:
        """SERIAL2 (MAVLink 2 by the firmware's default): free for an operator's ground station."""
        return f"tcp:127.0.0.1:{self.sitl.options.port + 3}"


def aircraft_options(scenario: Scenario, vehicle_id: int, binary: Path, instance: int, *, speedup: float,
                     start_time_unix_s: int) -> FirmwareOptions:
    """One aircraft's firmware command line: home at its initial position and heading."""
    spec, origin = scenario.vehicle(vehicle_id), scenario.origin
    lat, lon, _ = enu_to_geodetic(*spec.initial_position_m, 0.0, origin)
    heading_deg = math.degrees(float(phi_to_heading_cw_from_north(spec.initial_heading_rad))) % 360.0
    return FirmwareOptions(
        binary, instance=instance, speedup=speedup, sysid=vehicle_id,
        home=Home(float(lat), float(lon), origin.alt_m, round(heading_deg, 3)),
        start_time_unix_s=start_time_unix_s,
    )


class FirmwareFleet:
    """:meth:`start` brings every aircraft up; :meth:`start_truth` hands their links to truth
    readers; :meth:`stop` stops them all (also as a context manager)."""

    def __init__(self, scenario: Scenario, binary: Path, log_dir: Path, *, speedup: float, start_time_unix_s: int,
                 altitude_m: float, loiter_radius_m: float, wind: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 first_instance: int = 0) -> None:
        self.scenario = scenario
        self.start_time_unix_s = start_time_unix_s
        self.speedup = speedup
        # set at bring-up; the wind is the firmware simulator's (speed m/s, from degrees clockwise from
        # north, turbulence m/s)
        self.params = {"TKOFF_ALT": altitude_m, "WP_LOITER_RAD": loiter_radius_m, "SIM_WIND_SPD": wind[0],
                       "SIM_WIND_DIR": wind[1], "SIM_WIND_TURB": wind[2], **GCS_FAILSAFE}
        self.aircraft: dict[int, FirmwareAircraft] = {}
        instance = first_instance
        for v in scenario.vehicles:
            instance = free_instance(instance)
            options = aircraft_options(scenario, v.id, binary, instance, speedup=speedup,
                                       start_time_unix_s=start_time_unix_s)
            self.aircraft[v.id] = FirmwareAircraft(v.id, FirmwareSitl(options, log_dir / f"arduplane-{v.id}.log"))
            instance += 1

    def start(self) -> "FirmwareFleet":
        try:
            for a in self.aircraft.values():
                a.sitl.start()
            for a in self.aircraft.values():  # one after the other at once: their clocks start here
                a.conn = a.sitl.connect()
                a.heartbeat = GroundStationHeartbeat(a.conn, self.speedup).start()
            self._bring_up_all()
        except BaseException:
            self.stop()
            raise
        return self

    def _bring_up_all(self) -> None:
        errors: dict[int, BaseException] = {}

        def one(a: FirmwareAircraft) -> None:
            try:
                a.bring_up = bring_up(a.conn, sysid=a.vehicle_id, process=a.sitl, params=self.params)
                a.version = _read_version(a.conn, a.vehicle_id)
            except BaseException as exc:  # reported below, with the vehicle's id
                errors[a.vehicle_id] = exc

        threads = [threading.Thread(target=one, args=(a,), name=f"bring-up-{a.vehicle_id}")
                   for a in self.aircraft.values()]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            vid = min(errors)
            raise FleetBringUpFailed(vid, errors[vid])

    def sign(self, keys: dict[int, bytes]) -> None:
        """Each aircraft's firmware given its MAVLink signing key by SETUP_SIGNING on SERIAL0, the
        launcher's link, checked taken (``signing_setup.give_key``): from then on the firmware
        takes only commands signed with it on its other ports (the agent's, an operator's), and
        signs all it sends. SERIAL0 stays open to unsigned input, as ArduPilot keeps channel 0."""
        for a in self.aircraft.values():
            try:
                give_key(a.conn, SigningSetup(url=a.sitl.url, key=keys[a.vehicle_id], system_id=a.vehicle_id))
            except AutopilotError as exc:
                raise FleetBringUpFailed(a.vehicle_id, exc) from None

    def guided_swarm_time_s(self) -> float:
        """The swarm time (UTC) by which every aircraft was in GUIDED at the end of its bring-up."""
        return self.start_time_unix_s + max(a.bring_up.sim_ms for a in self.aircraft.values()) / 1e3

    def start_truth(self, on_truth: Callable[[TruthState], None], epoch_unix_s: float, rate_hz: float) -> None:
        """Every aircraft's SIM_STATE to ``on_truth``, on simulated time since ``epoch_unix_s``."""
        for a in self.aircraft.values():
            a.truth = TruthReader(a.conn, TruthStamper(a.vehicle_id, self.scenario.origin, epoch_unix_s),
                                  on_truth, rate_hz).start()

    def exited(self) -> list[str]:
        """A report for each firmware process that is no longer running."""
        return [f"arduplane-{a.vehicle_id} exited with status {a.sitl.proc.returncode}; its log ends:\n"
                f"{a.sitl.log_tail()}" for a in self.aircraft.values() if a.sitl.proc is not None and not a.sitl.alive()]

    def description(self) -> dict:
        """What flew, for metrics.json: the autopilot, its version, each aircraft's bring-up."""
        versions = {a.version for a in self.aircraft.values() if a.version is not None}
        v = next(iter(versions)) if len(versions) == 1 else None
        return {
            "name": "arduplane", "version": v.version if v else None, "release_type": v.release_type if v else None,
            "git_hash": v.git_hash if v else None, "binary": str(next(iter(self.aircraft.values())).sitl.options.binary),
            "bring_up_s": {str(a.vehicle_id): {p.name: round(p.sim_s or 0.0, 2) for p in a.bring_up.phases}
                           for a in self.aircraft.values() if a.bring_up is not None},
            "parameters": dict(self.params),
            # what each aircraft said of its own accord while it flew (a failsafe would be here)
            "statustexts": {str(a.vehicle_id): list(a.truth.statustexts) for a in self.aircraft.values()
                            if a.truth is not None},
        }

    def stop(self) -> None:
        for a in self.aircraft.values():
            if a.truth is not None:
                a.truth.stop()
            if a.heartbeat is not None:
                a.heartbeat.stop()
            if a.conn is not None:
                try:
                    a.conn.close()
                except OSError:
                    pass
            a.sitl.stop()

    def __enter__(self) -> "FirmwareFleet":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _read_version(conn, sysid: int) -> FirmwareVersion | None:
    """AUTOPILOT_VERSION, asked with MAV_CMD_REQUEST_MESSAGE; None if it does not come."""
    conn.mav.command_long_send(sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + VERSION_WAIT_S
    while time.monotonic() < deadline:
        m = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == sysid:
            return FirmwareVersion.from_message(m)
    return None
