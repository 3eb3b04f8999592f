"""The real ArduPlane SITL firmware: started, brought up to GUIDED in the air, stopped.

One aircraft is brought up once for the module at --speedup 10 (about 3 s of wall time); the
others only boot. Bounds are on the autopilot's own time; wall clocks only cap the waits. The
tests marked ``firmware`` fly it (tests/firmware.py); the rest need no firmware.
"""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.firmware.process import (
    GUIDED,
    BringUpTimeout,
    FirmwareExited,
    FirmwareNotFound,
    FirmwareOptions,
    FirmwareSitl,
    StepBounds,
    bring_up,
    free_instance,
)
from tests.firmware import firmware_binary

SPEEDUP = 10.0
SYSID = 7


def _plane_parm(directory: Path) -> Path:
    """A defaults file for a stand-in executable that never reads it."""
    path = directory / "plane.parm"
    path.write_text("AIRSPEED_CRUISE 22\n")
    return path


def test_a_missing_binary_is_named_with_the_option_and_the_variable_that_give_one(tmp_path):
    missing = tmp_path / "no" / "arduplane"
    with pytest.raises(FirmwareNotFound) as err:
        FirmwareSitl(FirmwareOptions(missing)).start()
    assert str(missing) in str(err.value)
    assert "--arduplane" in str(err.value) and "ARDUPLANE_SITL" in str(err.value)
    assert "ArduPlane 4.6.x SITL executable" in str(err.value)
    assert err.value.path == missing


def test_a_missing_defaults_file_is_named_with_the_variable_that_gives_one(tmp_path, monkeypatch):
    monkeypatch.delenv("ARDUPLANE_DEFAULTS", raising=False)
    with pytest.raises(FirmwareNotFound) as err:
        FirmwareSitl(FirmwareOptions(Path("/bin/true"))).start()
    assert err.value.path == Path("/bin/plane.parm")
    assert "defaults file not found" in str(err.value) and "ARDUPLANE_DEFAULTS" in str(err.value)


def test_the_defaults_come_from_the_variable_before_the_file_beside_the_binary(tmp_path, monkeypatch):
    monkeypatch.setenv("ARDUPLANE_DEFAULTS", str(tmp_path / "elsewhere.parm"))
    assert FirmwareOptions(Path("/opt/ap/arduplane")).defaults_path() == tmp_path / "elsewhere.parm"
    explicit = tmp_path / "given.parm"
    assert FirmwareOptions(Path("/opt/ap/arduplane"), defaults=explicit).defaults_path() == explicit
    monkeypatch.delenv("ARDUPLANE_DEFAULTS")
    assert FirmwareOptions(Path("/opt/ap/arduplane")).defaults_path() == Path("/opt/ap/plane.parm")


def test_a_binary_that_cannot_be_executed_is_refused(tmp_path):
    plain = tmp_path / "arduplane"
    plain.write_text("")
    plain.chmod(stat.S_IRUSR | stat.S_IWUSR)
    with pytest.raises(FirmwareNotFound, match="not executable"):
        FirmwareSitl(FirmwareOptions(plain)).start()


def test_the_command_line(monkeypatch):
    monkeypatch.delenv("ARDUPLANE_DEFAULTS", raising=False)
    binary = Path("/opt/ap/arduplane")
    cmd = FirmwareOptions(binary, instance=3, speedup=5, sysid=9).command()
    assert cmd[0] == str(binary)
    assert cmd[cmd.index("--model") + 1] == "plane"
    assert cmd[cmd.index("--speedup") + 1] == "5"
    assert cmd[cmd.index("--defaults") + 1] == "/opt/ap/plane.parm"
    assert "-I3" in cmd and "-w" in cmd
    assert cmd[cmd.index("--home") + 1] == "51.5,-0.1,50.0,0.0"
    assert cmd[cmd.index("--sysid") + 1] == "9"
    assert "-P" not in cmd  # 4.6.3 loads the defaults over -P: parameters go over MAVLink
    assert FirmwareOptions(binary, instance=3).port == 5790


def test_a_firmware_that_exits_is_reported_with_its_log(tmp_path):
    sitl = FirmwareSitl(FirmwareOptions(Path("/bin/false"), defaults=_plane_parm(tmp_path)),
                        log_path=tmp_path / "false.log").start()
    try:
        with pytest.raises(FirmwareExited, match="exited with status 1"):
            sitl.connect(timeout_s=30)
    finally:
        sitl.stop()
    assert not sitl.workdir.exists()


def test_a_working_directory_given_is_kept_after_the_stop(tmp_path):
    workdir = tmp_path / "aircraft"
    workdir.mkdir()
    sitl = FirmwareSitl(FirmwareOptions(Path("/bin/false"), defaults=_plane_parm(tmp_path)),
                        log_path=tmp_path / "false.log", workdir=workdir).start()
    sitl.proc.wait(timeout=30)
    sitl.stop()
    assert sitl.workdir == workdir and workdir.is_dir()


def _processes_in_group(pgid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid:
                out.append(int(entry))
    return out


@pytest.mark.firmware
def test_a_step_that_overruns_names_itself_and_stop_leaves_nothing(tmp_path):
    sitl = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(20), speedup=SPEEDUP),
                        log_path=tmp_path / "arduplane.log").start()
    try:
        conn = sitl.connect()
        with pytest.raises(BringUpTimeout) as err:  # ready to arm takes ~23 s of autopilot time
            bring_up(conn, process=sitl, bounds=StepBounds(ready_sim_s=2.0))
        assert err.value.step == "ready to arm"
        assert "SYS_STATUS" in err.value.last_seen and "autopilot time" in err.value.last_seen
        assert sitl.alive()
        assert (sitl.workdir / "eeprom.bin").exists()
        conn.close()
    finally:
        sitl.stop()
    pgid = sitl.proc.pid
    assert sitl.proc.returncode is not None
    assert _processes_in_group(pgid) == []
    assert not sitl.workdir.exists()
    assert sitl.log_path.stat().st_size > 0


@pytest.fixture(scope="module")
def airborne(tmp_path_factory):
    """One aircraft brought up to GUIDED at TKOFF_ALT: (process, connection, BringUp)."""
    log = tmp_path_factory.mktemp("firmware") / "arduplane.log"
    sitl = FirmwareSitl(FirmwareOptions(firmware_binary(), instance=free_instance(20), speedup=SPEEDUP,
                                        sysid=SYSID), log_path=log).start()
    try:
        conn = sitl.connect()
        up = bring_up(conn, sysid=SYSID, process=sitl, params={"TKOFF_ALT": 40.0, "WP_LOITER_RAD": 90.0})
        yield sitl, conn, up
        conn.close()
    finally:
        sitl.stop()


@pytest.mark.firmware
def test_brought_up_to_guided_in_the_air(airborne):
    _, _, up = airborne
    assert [p.name for p in up.phases] == ["heartbeat", "streams", "ready", "takeoff", "arm", "climb", "guided"]
    hb = up.last["HEARTBEAT"]
    assert hb.custom_mode == GUIDED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert up.takeoff_alt_m == 40.0  # set by the bring-up (the firmware's default is 50 m)
    assert up.last["GLOBAL_POSITION_INT"].relative_alt >= 0.95 * up.takeoff_alt_m * 1000
    # ready to arm after the GPS fix and the EKF, about 23 s of autopilot time after boot
    assert up.first_ms["gps_3d_fix"] <= up.first_ms["ekf"] <= up.first_ms["prearm"]
    assert 10_000 <= up.first_ms["prearm"] <= 60_000


@pytest.mark.firmware
def test_the_bring_up_sets_its_parameters_over_mavlink(airborne):
    _, conn, _ = airborne
    conn.mav.param_request_read_send(SYSID, mavlink.MAV_COMP_ID_AUTOPILOT1, b"WP_LOITER_RAD", -1)
    m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
    while m is not None and m.param_id != "WP_LOITER_RAD":
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
    assert m is not None and m.param_value == 90.0


@pytest.mark.firmware
def test_heartbeat_identity(airborne):
    _, _, up = airborne
    hb = up.last["HEARTBEAT"]
    assert hb.get_srcSystem() == SYSID
    assert hb.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
    assert hb.type == mavlink.MAV_TYPE_FIXED_WING
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


@pytest.mark.firmware
def test_system_time_carries_utc_once_the_gps_has_time(airborne):
    _, _, up = airborne
    assert up.first_ms["utc"] >= up.first_ms["gps_3d_fix"] > 0  # no UTC before the GPS has time
    st = up.last["SYSTEM_TIME"]
    boot_utc_s = st.time_unix_usec / 1e6 - st.time_boot_ms / 1e3
    assert abs(boot_utc_s - time.time()) < 86400.0  # the firmware's clock is UTC, not a count from zero


@pytest.mark.firmware
def test_it_stays_guided_and_streams_positions(airborne):
    sitl, conn, up = airborne
    positions, deadline = [], time.monotonic() + 30.0
    while len(positions) < 20 and time.monotonic() < deadline:
        m = conn.recv_match(type=["GLOBAL_POSITION_INT", "HEARTBEAT"], blocking=True, timeout=0.5)
        if m is not None and m.get_srcSystem() == SYSID:
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
                assert m.custom_mode == GUIDED
            elif m.get_type() == "GLOBAL_POSITION_INT":
                positions.append(m)
    assert len(positions) == 20 and sitl.alive()
    assert all(p.relative_alt > 0.5 * up.takeoff_alt_m * 1000 for p in positions)
