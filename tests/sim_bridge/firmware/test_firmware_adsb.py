"""The firmware's ADS-B traffic against our SITL's (docs/mavlink.md, "Traffic (ADS-B)"): ArduPlane
4.6.3's own simulated receiver (SIM_ADSB_COUNT, ADSB_TYPE = 1) as the agent's link reads it. Flown
only where ARDUPLANE_SITL is set (tests/firmware.py)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, free_instance
from sim_bridge.sitl.adsb import HEARD_FLAGS, HEARD_TSLC_S, SQUAWK
from swarm_agent.core.frames import GeoOrigin
from swarm_agent.transport import mavlink_codec as codec
from tests.firmware import find_defaults, firmware_binary

TRAFFIC = 3
REPORTS_EACH = 3


@pytest.mark.firmware
def test_the_firmwares_simulated_traffic_carries_the_fields_our_sitl_sends_and_decodes(tmp_path):
    binary = firmware_binary()
    find_defaults()
    defaults = tmp_path / "plane_adsb.parm"
    defaults.write_text(Path(FirmwareOptions(binary).defaults_path()).read_text()
                        + f"\nSIM_ADSB_COUNT {TRAFFIC}\nADSB_TYPE 1\n")
    options = FirmwareOptions(binary, instance=free_instance(), speedup=5.0, defaults=defaults)
    origin = GeoOrigin(options.home.lat_deg, options.home.lon_deg, options.home.alt_m)
    reports: dict[int, list] = {}
    with FirmwareSitl(options, log_path=tmp_path / "arduplane.log") as sitl:
        conn = sitl.connect()
        # the simulated receiver starts 10 s after boot; wall time only caps the wait
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline and (len(reports) < TRAFFIC
                                               or min(len(r) for r in reports.values()) < REPORTS_EACH):
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = conn.recv_match(type="ADSB_VEHICLE", blocking=True, timeout=1.0)
            if msg is not None:
                reports.setdefault(msg.ICAO_address, []).append(msg)
    assert len(reports) >= TRAFFIC, sitl.log_tail()
    for messages in reports.values():
        for msg in messages:
            assert (msg.flags, msg.tslc, msg.squawk) == (HEARD_FLAGS, HEARD_TSLC_S, SQUAWK)
            assert msg.altitude_type == mavlink.ADSB_ALTITUDE_TYPE_PRESSURE_QNH
            assert msg.callsign.startswith("SIM")
            report = codec.traffic_report(msg, origin, 100.0)  # every field valid: nothing refused
            assert report.velocity_en_m_s is not None and report.altitude_m is not None
            assert report.time_s == 100.0 - HEARD_TSLC_S
