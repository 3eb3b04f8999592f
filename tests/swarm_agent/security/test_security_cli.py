"""swarm-keys: generating a fleet's keys, refusing to overwrite them, revoking a vehicle."""

from __future__ import annotations

import argparse

import pytest

from swarm_agent.security.cli import main, vehicle_ids
from swarm_agent.security.keys import load_roster, load_vehicle_key


def test_id_lists_take_ranges_and_single_ids():
    assert vehicle_ids("1-3,7") == [1, 2, 3, 7]


@pytest.mark.parametrize("text", ["0", "3-1", "x", "1-"])
def test_bad_id_lists_are_refused(text):
    with pytest.raises(argparse.ArgumentTypeError):
        vehicle_ids(text)


def test_generate_writes_a_key_per_vehicle_and_the_roster(tmp_path):
    assert main(["generate", "--out", str(tmp_path), "--ids", "1-3"]) == 0
    roster = load_roster(tmp_path / "roster.toml")
    assert sorted(roster.public_keys) == [1, 2, 3]
    assert load_vehicle_key(tmp_path / "vehicle-2.key", 2).public_key == roster.public_keys[2]


def test_generate_never_overwrites_keys_without_force(tmp_path, capsys):
    main(["generate", "--out", str(tmp_path), "--ids", "1"])
    before = (tmp_path / "vehicle-1.key").read_text()
    assert main(["generate", "--out", str(tmp_path), "--ids", "1"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (tmp_path / "vehicle-1.key").read_text() == before
    assert main(["generate", "--out", str(tmp_path), "--ids", "1", "--force"]) == 0
    assert (tmp_path / "vehicle-1.key").read_text() != before


def test_revoke_adds_to_the_revoked_list_and_keeps_the_keys(tmp_path):
    main(["generate", "--out", str(tmp_path), "--ids", "1-3"])
    keys = load_roster(tmp_path / "roster.toml").public_keys
    assert main(["revoke", str(tmp_path / "roster.toml"), "2"]) == 0
    assert main(["revoke", str(tmp_path / "roster.toml"), "3"]) == 0
    roster = load_roster(tmp_path / "roster.toml")
    assert roster.revoked == {2, 3} and roster.public_keys == keys
