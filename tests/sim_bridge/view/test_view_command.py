"""``swarm-sim view``'s refusals: each names what is missing (exit 2, nothing served)."""

from __future__ import annotations

from sim_bridge.cli import main
from swarm_agent.exit_codes import EXIT_CONFIG
from tests.conftest import CONFIG


def test_view_needs_one_thing_to_show(capsys):
    assert main(["view"]) == EXIT_CONFIG
    assert "RUN_DIR" in capsys.readouterr().err


def test_view_refuses_a_replay_and_a_live_swarm_at_once(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--live", str(tmp_path)]) == EXIT_CONFIG
    assert "--live" in capsys.readouterr().err


def test_attaching_to_a_directory_no_run_writes_is_refused(tmp_path, capsys):
    assert main(["view", "--live", str(tmp_path)]) == EXIT_CONFIG
    assert "view.json" in capsys.readouterr().err


def test_attaching_to_a_signed_swarm_needs_its_roster(capsys):
    assert main(["view", "--scenario", str(CONFIG / "sitl_headon.toml"), "--connect", "tcp/127.0.0.1:7447"]) == EXIT_CONFIG
    assert "--peer-roster" in capsys.readouterr().err


def test_attaching_needs_to_know_where_the_sessions_are(capsys):
    assert main(["view", "--scenario", str(CONFIG / "sitl_headon.toml")]) == EXIT_CONFIG
    assert "--connect" in capsys.readouterr().err
