"""An autopilot for the signing tests, on loopback, that can be restarted with what it stored:
``arduplane``, the firmware (its eeprom.bin in a working directory of the test's, started again
without ``-w``), or ``our_sitl`` (its ``--signing-key-store`` in the test's directory).

Three links to it: ``trusted``, where an operator sets a key up (the firmware's SERIAL0, which
it reads unsigned whatever its key); ``companion``, the agent's (SERIAL1, where the key is
required); ``other``, a second client's (SERIAL2). Our SITL has one endpoint for all three, on
which the key is required.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import FirmwareOptions, FirmwareSitl, free_instance
from sim_bridge.sitl import launch
from tests.firmware import ARDUPLANE, firmware_binary
from tests.sim_bridge.sitl.sitl_harness import SitlProcess

SYSID = 3
SPEEDUP = 10.0
COMPANION = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
REQUEST = mavlink.MAVLink_command_long_message(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_REQUEST_MESSAGE,
                                               0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
AUTOPILOTS = [ARDUPLANE, "our_sitl"]
WALL_CAP_S = 30.0


class KeyedAutopilot:
    def __init__(self, kind: str, directory: Path) -> None:
        self.kind = kind
        self.directory = directory
        self.starts = 0
        self._firmware: FirmwareSitl | None = None
        self._sitl: SitlProcess | None = None
        self.trusted = self.companion = self.other = ""

    def start(self) -> "KeyedAutopilot":
        self.starts += 1
        log = self.directory / f"{self.kind}-{self.starts}.log"
        if self.kind == "arduplane":
            workdir = self.directory / "arduplane"
            workdir.mkdir(exist_ok=True)
            options = FirmwareOptions(firmware_binary(), instance=free_instance(50), speedup=SPEEDUP, sysid=SYSID,
                                      wipe=self.starts == 1)
            self._firmware = FirmwareSitl(options, log_path=log, workdir=workdir).start()
            # it runs once SERIAL0 has been connected to, and waits again if that closes before its
            # start-up is over: its heartbeats say CALIBRATING until then (measured), STANDBY after
            ground = self._firmware.connect()
            deadline = time.monotonic() + WALL_CAP_S
            while time.monotonic() < deadline:
                m = ground.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if m is not None and m.system_status == mavlink.MAV_STATE_STANDBY:
                    break
            ground.close()
            self.trusted = self._firmware.url
            self.companion = f"tcp:127.0.0.1:{options.companion_port}"
            self.other = f"tcp:127.0.0.1:{options.companion_port + 1}"
        else:
            store = self.directory / "sitl-signing.key"
            self._sitl = SitlProcess(launch.command(["--speedup", f"{SPEEDUP:g}", "--sysid", str(SYSID),
                                                     "--signing-key-store", str(store)]), log)
            self.trusted = self.companion = self.other = f"tcp:127.0.0.1:{self._sitl.port()}"
        return self

    def stop(self) -> None:
        if self._firmware is not None:
            self._firmware.stop()
        if self._sitl is not None:
            self._sitl.stop()
        self._firmware = self._sitl = None

    def restart(self) -> None:
        self.stop()
        self.start()

    def client(self, url: str, key: bytes | None = None, source_component: int = COMPANION) -> "Client":
        return Client(url, key, source_component)


class Client:
    """A connection as component ``source_component`` that signs with ``key`` (None: does not
    sign) and reads whatever comes."""

    def __init__(self, url: str, key: bytes | None, source_component: int) -> None:
        self.component = source_component
        self.conn = mavutil.mavlink_connection(url, source_system=SYSID, source_component=source_component, retries=20)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)

    def close(self) -> None:
        self.conn.close()

    def _recv(self):
        m = self.conn.recv_match(blocking=True, timeout=0.2)
        return None if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != SYSID else m

    def heartbeat(self):
        deadline = time.monotonic() + WALL_CAP_S
        while time.monotonic() < deadline:
            m = self._recv()
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
                return m
        raise AssertionError("no HEARTBEAT from the autopilot")

    def answered(self, heartbeats: int = 3) -> bool:
        """Whether a REQUEST_MESSAGE (AUTOPILOT_VERSION) is answered before ``heartbeats`` more
        autopilot heartbeats (one a second of its time): nothing it streams unasked has a time."""
        self.heartbeat()  # and, signing, its timestamp taken by ours
        self.conn.mav.send(REQUEST)
        deadline = time.monotonic() + WALL_CAP_S
        while time.monotonic() < deadline:
            m = self._recv()
            if m is None:
                continue
            if m.get_type() == "COMMAND_ACK" and m.command == REQUEST.command and m.target_component == self.component:
                return True
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
                heartbeats -= 1
                if heartbeats == 0:
                    return False
        raise AssertionError("no HEARTBEAT from the autopilot")


def key_file_mode(path: Path) -> int:
    return os.stat(path).st_mode & 0o777

