"""An aircraft's signing key file: what it may hold, who may read it, and how the agent is given it."""

from __future__ import annotations

import os

import pytest

from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.signing_key import read_key_file, write_key_file

KEY = bytes(range(1, 33))


def _file(path, data: bytes, mode: int = 0o600):
    path.write_bytes(data)
    os.chmod(path, mode)
    return path


def test_a_key_file_holds_32_raw_bytes_or_64_hex_digits(tmp_path):
    assert read_key_file(_file(tmp_path / "raw.key", KEY)) == KEY
    assert read_key_file(_file(tmp_path / "hex.key", KEY.hex().encode() + b"\n")) == KEY


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o660])
def test_a_key_file_group_or_others_may_read_or_write_is_refused_naming_the_setting(tmp_path, mode):
    path = _file(tmp_path / "k.key", KEY.hex().encode(), mode)
    with pytest.raises(ConfigError) as raised:
        read_key_file(path, "--signing-key-file")
    (violation,) = raised.value.violations
    assert violation.rule == "signing_key_file"
    assert violation.message.startswith(f"--signing-key-file: {path} may be read or written by group or others")
    assert "chmod 600" in violation.message


@pytest.mark.parametrize("data", [b"", KEY[:31], KEY.hex()[:62].encode(), b"x" * 64, bytes(32), b"00" * 32])
def test_a_key_file_holding_anything_but_a_key_is_refused(tmp_path, data):
    with pytest.raises(ConfigError, match=r"\[signing_key_file\] agent\.signing_key_file \(.*k\.key\)"):
        read_key_file(_file(tmp_path / "k.key", data))


def test_a_missing_key_file_is_refused_naming_the_setting(tmp_path):
    with pytest.raises(ConfigError, match=r"agent\.signing_key_file: cannot read .*absent\.key"):
        read_key_file(tmp_path / "absent.key")


def test_a_written_key_file_is_its_owners_only_and_reads_back(tmp_path):
    path = tmp_path / "k.key"
    write_key_file(path, KEY)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert path.read_text() == KEY.hex() + "\n"
    assert read_key_file(path) == KEY
    assert os.listdir(tmp_path) == ["k.key"]


def test_a_key_in_the_scenario_is_retired_saying_where_keys_go():
    with pytest.raises(ConfigError) as raised:
        AgentSettings.from_dict({"signing_key_hex": KEY.hex()})
    (violation,) = raised.value.violations
    assert violation.rule == "retired"
    assert "agent.signing_key_hex: retired:" in violation.message and "signing_key_file" in violation.message


def test_the_agent_refuses_to_start_with_a_key_file_others_may_read(tmp_path, capsys):
    from swarm_agent import cli
    from swarm_agent.exit_codes import EXIT_CONFIG
    from tests.conftest import CONFIG

    path = _file(tmp_path / "k.key", KEY.hex().encode(), 0o644)
    assert cli.main(["--config", str(CONFIG / "sitl_headon.toml"), "--vehicle", "1",
                     "--signing-key-file", str(path)]) == EXIT_CONFIG
    assert "[signing_key_file] --signing-key-file:" in capsys.readouterr().err
