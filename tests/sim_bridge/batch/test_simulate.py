"""The batch simulator, and the paper's claims measured on it."""

import json

import numpy as np
import pytest

from sim_bridge.batch.simulate import simulate
from sim_bridge.cli import main
from sim_bridge.output.metrics import compute_metrics
from sim_bridge.radio import RadioParams
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG


@pytest.fixture(scope="module")
def paper8_metrics():
    scenario = load_scenario(CONFIG / "paper8.toml")
    return compute_metrics(simulate(scenario, record_every_s=0.1).record)


@pytest.fixture(scope="module")
def headon_metrics():
    scenario = load_scenario(CONFIG / "headon2.toml")
    return compute_metrics(simulate(scenario).record)


def test_paper8_vehicles_never_come_closer_than_r(paper8_metrics):
    assert paper8_metrics["separation_violations"] == 0
    assert paper8_metrics["min_vehicle_distance_m"] > paper8_metrics["params"]["r_m"]


def test_paper8_auxiliaries_never_come_closer_than_r_alpha(paper8_metrics):
    assert paper8_metrics["aux_violations"] == 0
    assert paper8_metrics["min_aux_distance_m"] > paper8_metrics["params"]["r_alpha_m"]


def test_paper8_every_vehicle_stays_within_r_b_of_its_auxiliary(paper8_metrics):
    for v in paper8_metrics["vehicles"]:
        assert v["max_aux_offset_m"] <= v["r_b_m"] + 1e-6, v["id"]


def test_paper8_turn_rates_respect_their_limits(paper8_metrics):
    for v in paper8_metrics["vehicles"]:
        assert v["max_abs_turn_rate_rad_s"] <= v["turn_rate_limit_rad_s"] + 1e-9


def test_paper8_conflict_starts_when_the_tracks_converge(paper8_metrics):
    # All desired tracks pass near the origin around t = 2R = 80 s.
    assert 40.0 < paper8_metrics["conflicts"][0]["start_s"] < 80.0


def test_headon_encounter_resolves_and_both_converge(headon_metrics):
    # Corollary 6.1: two vehicles whose tracks end up more than R apart both converge.
    assert headon_metrics["separation_violations"] == 0
    assert headon_metrics["conflicts"], "the encounter should produce a conflict"
    assert headon_metrics["conflicts"][-1]["end_s"] < 0.8 * headon_metrics["duration_s"]
    assert headon_metrics["all_converged"]


def test_headon_pair_turns_clockwise_around_each_other():
    scenario = load_scenario(CONFIG / "headon2.toml")
    record = simulate(scenario, duration_s=140.0).record
    # Vehicle 1 comes from the west, vehicle 2 from the east. Turning the pair clockwise about
    # its midpoint moves the western one north and the eastern one south.
    k = int(np.argmax(np.hypot(*(record.desired_position_m[:, 0] - record.position_m[:, 0]).T)))
    assert record.position_m[k, 0, 1] > 0 > record.position_m[k, 1, 1]


@pytest.mark.slow
def test_simulation_is_deterministic():
    scenario = load_scenario(CONFIG / "paper8.toml")
    radio = RadioParams(loss_probability=0.2, latency_s=0.05, jitter_s=0.03, seed=11)
    a = simulate(scenario, duration_s=20.0, radio=radio).record
    b = simulate(scenario, duration_s=20.0, radio=radio).record
    assert np.array_equal(a.position_m, b.position_m)
    assert np.array_equal(a.aux_position_m, b.aux_position_m)


@pytest.mark.slow
def test_radio_seed_changes_the_run():
    scenario = load_scenario(CONFIG / "headon2.toml")
    runs = [
        simulate(scenario, duration_s=110.0, radio=RadioParams(loss_probability=0.5, seed=s)).record
        for s in (1, 2)
    ]
    assert not np.array_equal(runs[0].aux_position_m, runs[1].aux_position_m)


@pytest.mark.slow
def test_lossy_delayed_links_still_keep_headon_separation():
    scenario = load_scenario(CONFIG / "headon2.toml")
    radio = RadioParams(loss_probability=0.3, latency_s=0.1, jitter_s=0.05, seed=3)
    result = simulate(scenario, radio=radio)
    metrics = compute_metrics(result.record)
    assert metrics["separation_violations"] == 0 and metrics["aux_violations"] == 0
    assert result.radio_stats["links_heard"] > 0


def test_heterogeneous_crossing_keeps_separation_and_converges():
    metrics = compute_metrics(simulate(load_scenario(CONFIG / "crossing4.toml")).record)
    assert metrics["separation_violations"] == 0 and metrics["aux_violations"] == 0
    assert metrics["all_converged"]


@pytest.mark.slow
def test_batch_cli_writes_the_whole_run_output(tmp_path):
    out = tmp_path / "run"
    code = main(["batch", str(CONFIG / "paper8.toml"), "--out", str(out), "--duration", "30", "--no-progress",
                 "--set", "swarm.h_alpha_m=21.5"])
    assert code == 0
    for name in ("metrics.json", "timeseries.csv", "trajectories.png", "separation.png", "tracking_error.png"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["mode"] == "batch" and metrics["scenario"] == "paper8"
    assert metrics["params"]["h_alpha_m"] == 21.5
    assert metrics["duration_s"] == pytest.approx(30.0)


def test_batch_cli_refuses_a_bad_override_with_exit_2(tmp_path, capsys):
    code = main(["batch", str(CONFIG / "paper8.toml"), "--out", str(tmp_path), "--set", "swarm.h_alpha_m=50"])
    assert code == 2
    assert "radius_order" in capsys.readouterr().err


def test_check_accepts_a_good_scenario(capsys):
    assert main(["check", str(CONFIG / "sitl_headon.toml")]) == 0
    assert "accepted" in capsys.readouterr().out


def test_check_reports_every_margin_term_of_a_batch_run(capsys):
    assert main(["check", str(CONFIG / "paper8.toml"), "--set", "radio.latency_s=0.2"]) == 0
    out = capsys.readouterr().out
    assert all(term in out for term in ("control_period", "turn_response", "aux_step", "peer_age", "r_alpha 19.1400 ->"))
    assert "not applied" in out


def test_check_refuses_margins_that_leave_no_band(capsys):
    assert main(["check", str(CONFIG / "paper8.toml"), "--set", "margins.apply=true", "--set", "radio.latency_s=0.9",
                 "--set", "batch.turn_lag_s=1.0"]) == 2
    assert "margin_room" in capsys.readouterr().err


def test_check_warns_of_a_silent_aircraft_that_could_stray_beyond_the_ghost_margin(capsys):
    # 12 m/s x 3 s + 400 m loiter > r_alpha - r - max r_B = 345.6 m
    assert main(["check", str(CONFIG / "sitl_headon.toml"), "--set", "sitl.loiter_radius_m=400"]) == 0
    out = capsys.readouterr().out
    assert out.count("warning: [ghost_margin]") == 2 and "vehicles[id=1]: once silent" in out


def test_check_warns_of_an_initial_heading_beyond_remark_4_1(capsys):
    assert main(["check", str(CONFIG / "headon2.toml")]) == 0
    assert "warning: [initial_heading] vehicles[id=2]" in capsys.readouterr().out


@pytest.mark.parametrize("override, names", [
    ("agent.control_rate_hz=0", "agent.control_rate_hz"),
    ("agent.bank_limit_deg=10", "vehicles[id=1]: omega_bar"),
    ("agent.peer_area_cell_m=1000", "agent.peer_area_cell_m: 1000 m would miss peers"),
    ("radio.loss_probability=2", "radio.loss_probability"),
    ("sitl.roll_tc_s=-0.5", "sitl.roll_tc_s: must be > 0"),
])
def test_check_refuses_what_a_swarm_run_would_refuse_naming_the_field(override, names, capsys):
    assert main(["check", str(CONFIG / "sitl_headon.toml"), "--set", override]) == 2
    assert names in capsys.readouterr().err


def test_check_lists_the_problems_of_every_table_together(capsys):
    code = main(["check", str(CONFIG / "sitl_headon.toml"), "--set", "agent.control_rate_hz=-1",
                 "--set", "sitl.truth_rate_hz=0"])
    err = capsys.readouterr().err
    assert code == 2 and "agent.control_rate_hz" in err and "sitl.truth_rate_hz" in err
