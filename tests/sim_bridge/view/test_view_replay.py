"""Replays: the playback clock and what can be replayed (run directories, encounters)."""

from __future__ import annotations

import pytest

from sim_bridge.batch.simulate import simulate
from sim_bridge.output.run_files import write_run_output
from sim_bridge.view.replay import ReplayError, ReplaySource, load_replay
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG
from tests.sim_bridge.records import head_on


class Clock:
    """Wall time the test moves by hand."""

    def __init__(self):
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def playing(rate: float = 2.0):
    clock = Clock()
    source = ReplaySource(head_on(), clock=clock, rate=rate)
    source.control({"command": "play"})
    return source, clock


def test_a_replay_starts_paused_at_its_first_sample():
    source = ReplaySource(head_on(), clock=Clock())
    assert not source.state().playing and source.frame().t_s == 0.0


def test_playing_advances_simulated_time_at_the_rate_asked():
    source, clock = playing(rate=2.0)
    clock.now_s = 5.0
    assert source.time_s() == 10.0 and source.frame().t_s == 10.0


def test_pausing_holds_the_time():
    source, clock = playing()
    clock.now_s = 5.0
    source.control({"command": "pause"})
    clock.now_s = 50.0
    assert source.time_s() == 10.0


def test_the_end_pauses_the_replay_there():
    source, clock = playing()
    clock.now_s = 1e6
    state = source.state()
    assert state.t_s == 100.0 and not state.playing


def test_play_at_the_end_starts_again():
    source, clock = playing()
    clock.now_s = 1e6
    source.control({"command": "play"})
    assert source.time_s() == 0.0


def test_seek_is_held_to_the_recorded_span():
    source, _ = playing()
    assert source.control({"command": "seek", "t_s": -5}).t_s == 0.0
    assert source.control({"command": "seek", "t_s": 1e9}).t_s == 100.0


def test_a_rate_change_keeps_the_time_reached():
    source, clock = playing(rate=1.0)
    clock.now_s = 4.0
    source.control({"command": "rate", "rate": 10})
    clock.now_s = 5.0
    assert source.time_s() == 14.0


def test_a_paused_replay_gives_the_same_frame_object():
    source = ReplaySource(head_on(), clock=Clock())
    assert source.frame() is source.frame()


@pytest.mark.parametrize("message", [{"command": "rate", "rate": 0}, {"command": "rate", "rate": "fast"},
                                     {"command": "seek", "t_s": None}, {"command": "jump"}, "play"])
def test_a_malformed_control_is_refused_naming_it(message):
    with pytest.raises(ReplayError) as err:
        ReplaySource(head_on(), clock=Clock()).control(message)
    assert err.value.what in ("rate", "seek", "command")


def test_a_run_directory_is_replayed_from_its_files(tmp_path):
    write_run_output(head_on(), tmp_path, plots=False)
    record = load_replay(tmp_path)
    assert list(record.ids) == [7, 9] and record.t_s[-1] == 100.0


def _encounter(path, duration_s: float = 20.0):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'[scenario]\nextends = "{CONFIG / "crossing4.toml"}"\nduration_s = {duration_s}\n')
    return path


def test_a_saved_encounter_is_flown_by_the_batch_simulator(tmp_path):
    path = _encounter(tmp_path / "e.toml")
    record = load_replay(path)
    expected = simulate(load_scenario(path)).record
    assert (record.position_m == expected.position_m).all() and record.t_s[-1] == pytest.approx(20.0)


def test_a_campaign_directory_needs_its_encounter_named(tmp_path):
    _encounter(tmp_path / "encounters" / "closest-1.toml")
    with pytest.raises(ReplayError) as err:
        load_replay(tmp_path)
    assert "closest-1" in str(err.value) and "--encounter" in str(err.value)


def test_a_named_encounter_of_a_campaign_is_flown(tmp_path):
    _encounter(tmp_path / "encounters" / "closest-1.toml", duration_s=5.0)
    assert load_replay(tmp_path, "closest-1").t_s[-1] == pytest.approx(5.0)


def test_an_unknown_encounter_is_refused_listing_the_saved_ones(tmp_path):
    _encounter(tmp_path / "encounters" / "closest-1.toml")
    with pytest.raises(ReplayError) as err:
        load_replay(tmp_path, "failing-9")
    assert "closest-1" in err.value.reason


def test_a_directory_with_nothing_to_replay_is_refused(tmp_path):
    with pytest.raises(ReplayError) as err:
        load_replay(tmp_path)
    assert err.value.what == str(tmp_path)
