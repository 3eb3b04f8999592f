"""swarm-agent setup-signing, on the firmware and on our SITL: a key made, set up over the trusted
link, checked and written where the agent reads it; sent again, rotated, or reported as not
taken with the key kept beside the key file."""

from __future__ import annotations

import pytest

from swarm_agent import cli
from swarm_agent.config.signing_key import read_key_file, write_key_file
from swarm_agent.exit_codes import EXIT_AUTOPILOT, EXIT_CONFIG, EXIT_OK
from tests.keyed_autopilot import AUTOPILOTS, KeyedAutopilot, key_file_mode

OTHER_KEY = bytes(range(100, 132))


@pytest.fixture(params=AUTOPILOTS)
def autopilot(request, tmp_path):
    ap = KeyedAutopilot(request.param, tmp_path).start()
    try:
        yield ap
    finally:
        ap.stop()


def _setup(url: str, key_file, *extra: str) -> int:
    return cli.main(["setup-signing", "--mavlink", url, "--key-file", str(key_file), "--timeout", "10", *extra])


def _answered(autopilot: KeyedAutopilot, key: bytes | None) -> bool:
    client = autopilot.client(autopilot.companion, key)
    try:
        return client.answered()
    finally:
        client.close()


def test_a_new_key_is_set_up_checked_and_written_for_the_agent_only(autopilot, tmp_path, capsys):
    key_file = tmp_path / "aircraft.key"
    assert _setup(autopilot.trusted, key_file) == EXIT_OK
    assert "system 3: signing key set up and checked" in capsys.readouterr().out
    assert key_file_mode(key_file) == 0o600
    key = read_key_file(key_file)
    assert not _answered(autopilot, None)  # the companion's link now requires it
    assert not _answered(autopilot, OTHER_KEY)
    assert _answered(autopilot, key)


def test_an_existing_key_file_is_sent_again_not_replaced(autopilot, tmp_path, capsys):
    key_file = tmp_path / "aircraft.key"
    write_key_file(key_file, OTHER_KEY)
    assert _setup(autopilot.trusted, key_file) == EXIT_OK
    assert "signing key sent again and checked" in capsys.readouterr().out
    assert read_key_file(key_file) == OTHER_KEY
    assert _answered(autopilot, OTHER_KEY)


def test_a_rotation_on_the_companions_link_is_signed_with_the_old_key_and_retires_it(autopilot, tmp_path):
    key_file = tmp_path / "aircraft.key"
    assert _setup(autopilot.trusted, key_file) == EXIT_OK
    old = read_key_file(key_file)
    assert _setup(autopilot.companion, key_file, "--new") == EXIT_OK
    new = read_key_file(key_file)
    assert new != old
    assert not _answered(autopilot, old)
    assert _answered(autopilot, new)


@pytest.mark.slow
def test_a_key_not_taken_is_an_autopilot_error_and_kept_beside_the_key_file(autopilot, tmp_path, capsys):
    keyed = tmp_path / "aircraft.key"
    assert _setup(autopilot.trusted, keyed) == EXIT_OK
    key_file = tmp_path / "another.key"
    # the companion's link requires the key the autopilot holds: an unsigned SETUP_SIGNING is dropped
    assert _setup(autopilot.companion, key_file) == EXIT_AUTOPILOT
    err = capsys.readouterr().err
    assert "SETUP_SIGNING not taken" in err and f"the key sent is in {key_file}.new" in err
    assert not key_file.exists()
    assert key_file_mode(tmp_path / "another.key.new") == 0o600
    assert _answered(autopilot, read_key_file(keyed))


def test_a_key_for_an_autopilot_that_requires_another_is_sent_signed_with_the_current_key_file(autopilot, tmp_path):
    held = tmp_path / "held.key"
    assert _setup(autopilot.trusted, held) == EXIT_OK
    key_file = tmp_path / "aircraft.key"
    assert _setup(autopilot.companion, key_file, "--current-key-file", str(held)) == EXIT_OK
    assert not _answered(autopilot, read_key_file(held))
    assert _answered(autopilot, read_key_file(key_file))


def test_a_key_file_that_cannot_be_written_is_refused_before_anything_is_sent(tmp_path, capsys):
    key_file = tmp_path / "absent-directory" / "aircraft.key"
    assert _setup("tcp:127.0.0.1:9", key_file) == EXIT_CONFIG
    assert "error: --key-file: cannot write" in capsys.readouterr().err
