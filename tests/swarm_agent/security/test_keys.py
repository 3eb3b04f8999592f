"""Key files, rosters and their checks: what `swarm-sim keys` writes and agents read."""

from __future__ import annotations

import os

import pytest

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.security_settings import SecuritySettings
from swarm_agent.security.keys import (Roster, RosterFile, VehicleKey, generate_keys, load_roster, load_vehicle_key,
                                       write_private)
from swarm_agent.security.peer_auth import peer_auth_for


def _rules(exc: ConfigError) -> set[str]:
    return {v.rule for v in exc.violations}


def test_generated_keys_are_owner_only_and_their_roster_loads_back(tmp_path):
    roster = generate_keys([1, 2, 3], tmp_path)
    for vid in (1, 2, 3):
        path = tmp_path / f"vehicle-{vid}.key"
        assert os.stat(path).st_mode & 0o777 == 0o600
        assert load_vehicle_key(path, vid).public_key == roster.public_keys[vid]
    assert load_roster(tmp_path / "roster.toml") == roster


def test_every_generated_key_is_different(tmp_path):
    roster = generate_keys(range(1, 9), tmp_path)
    assert len(set(roster.public_keys.values())) == 8


def test_a_key_file_others_may_read_is_refused(tmp_path):
    generate_keys([1], tmp_path)
    path = tmp_path / "vehicle-1.key"
    path.chmod(0o640)
    with pytest.raises(ConfigError) as info:
        load_vehicle_key(path, 1)
    assert _rules(info.value) == {"key_permissions"}


def test_another_vehicles_key_is_refused(tmp_path):
    generate_keys([2], tmp_path)
    with pytest.raises(ConfigError) as info:
        load_vehicle_key(tmp_path / "vehicle-2.key", 1)
    assert _rules(info.value) == {"key_vehicle"}


def test_a_key_file_with_a_short_seed_names_the_field(tmp_path):
    path = tmp_path / "k.key"
    write_private(path, 'vehicle_id = 1\ned25519_seed_hex = "abcd"\n')
    with pytest.raises(ConfigError, match="ed25519_seed_hex") as info:
        load_vehicle_key(path, 1)
    assert _rules(info.value) == {"key_hex"}


@pytest.mark.parametrize("text, rule", [
    ('[public_keys]\n1 = "zz"\n', "key_hex"),
    (f'[public_keys]\n0 = "{"00" * 32}"\n', "vehicle_id"),
    ('revoked = ["x"]\n', "vehicle_id"),
    ('revoked = 3\n', "revoked"),
    ('keys = {}\n', "unknown_key"),
    ('public_keys = 1\n', "public_keys"),
    ('[public_keys\n', "toml"),
])
def test_a_bad_roster_names_the_rule_it_breaks(tmp_path, text, rule):
    path = tmp_path / "roster.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_roster(path)
    assert rule in _rules(info.value)


def test_a_revoked_vehicle_has_no_key_to_verify_with():
    roster = Roster({1: b"\x01" * 32, 2: b"\x02" * 32}, frozenset({2}))
    assert roster.verify_key(1) == b"\x01" * 32
    assert roster.verify_key(2) is None
    assert roster.verify_key(3) is None


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_revocation_written_to_the_roster_file_is_picked_up_within_the_check_period(tmp_path):
    roster = generate_keys([1, 2], tmp_path)
    clock = Clock()
    watched = RosterFile(tmp_path / "roster.toml", check_period_s=1.0, clock=clock)
    (tmp_path / "roster.toml").write_text(Roster(roster.public_keys, frozenset({2})).to_toml() + "\n")
    assert watched.current().verify_key(2) is not None  # not looked at yet
    clock.t = 1.0
    assert watched.current().verify_key(2) is None
    assert (watched.reloads, watched.refused) == (1, 0)


def test_a_forced_look_reads_the_roster_file_at_once_changed_or_not(tmp_path):
    roster = generate_keys([1, 2], tmp_path)
    watched = RosterFile(tmp_path / "roster.toml", check_period_s=3600.0, clock=Clock())
    (tmp_path / "roster.toml").write_text(Roster(roster.public_keys, frozenset({2})).to_toml() + "\n")
    assert watched.current(force=True).verify_key(2) is None
    assert watched.current(force=True).verify_key(2) is None
    assert watched.reloads == 2


def test_a_roster_file_changed_into_nonsense_is_refused_and_the_old_roster_stays(tmp_path):
    roster = generate_keys([1, 2], tmp_path)
    clock = Clock()
    watched = RosterFile(tmp_path / "roster.toml", check_period_s=1.0, clock=clock)
    (tmp_path / "roster.toml").write_text("[public_keys\n")
    clock.t = 1.0
    assert watched.current() == roster
    assert (watched.reloads, watched.refused) == (0, 1)


def test_with_peer_auth_on_an_agent_without_keys_is_refused_naming_both_options():
    with pytest.raises(ConfigError, match="--peer-key and --peer-roster") as info:
        peer_auth_for(SecuritySettings(), "s", 1, None, None)
    assert _rules(info.value) == {"peer_auth"}


def test_an_agent_whose_key_is_not_the_rosters_is_refused(tmp_path):
    generate_keys([1], tmp_path / "a")
    generate_keys([1], tmp_path / "b")
    with pytest.raises(ConfigError) as info:
        peer_auth_for(SecuritySettings(), "s", 1, tmp_path / "a/vehicle-1.key", tmp_path / "b/roster.toml")
    assert _rules(info.value) == {"roster_key"}


def test_a_revoked_agent_is_refused_at_start_up(tmp_path):
    roster = generate_keys([1, 2], tmp_path)
    (tmp_path / "roster.toml").write_text(Roster(roster.public_keys, frozenset({1})).to_toml())
    with pytest.raises(ConfigError, match="revoked"):
        peer_auth_for(SecuritySettings(), "s", 1, tmp_path / "vehicle-1.key", tmp_path / "roster.toml")


def test_with_peer_auth_off_there_is_neither_signer_nor_verifier():
    assert peer_auth_for(SecuritySettings(peer_auth="off"), "s", 1, None, None) == (None, None)


@pytest.mark.parametrize("raw, rule", [
    ({"peer_auth": "hmac"}, "peer_auth"),
    ({"window_s": 0}, "positive"),
    ({"max_verifications_per_peer": 0}, "max_verifications_per_peer"),
    ({"roster": "x"}, "unknown_key"),
])
def test_a_bad_security_section_names_the_rule_it_breaks(raw, rule):
    with pytest.raises(ConfigError) as info:
        SecuritySettings.from_dict(raw)
    assert rule in _rules(info.value)


def test_a_vehicle_key_is_32_bytes():
    with pytest.raises(ValueError):
        VehicleKey(1, b"short")
