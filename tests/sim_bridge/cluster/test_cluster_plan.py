"""How a cluster run shares out its aircraft, and what each node is given."""

import hypothesis.strategies as st
from hypothesis import given

from sim_bridge.cluster.plan import MISSION_DIR, place, portable_scenario
from swarm_agent.config.scenario import load_scenario
from tests.conftest import CONFIG


@given(st.sets(st.integers(1, 250), min_size=1, max_size=60), st.integers(1, 12))
def test_every_aircraft_flies_on_exactly_one_node_in_blocks_of_ids(ids, nodes):
    blocks = place(list(ids), nodes)
    assert [vid for block in blocks for vid in block] == sorted(ids)
    assert len(blocks) == min(nodes, len(ids)) and all(blocks)


@given(st.integers(1, 100), st.integers(1, 12))
def test_the_blocks_differ_in_size_by_one_at_most(count, nodes):
    sizes = [len(block) for block in place(list(range(1, count + 1)), nodes)]
    assert max(sizes) - min(sizes) <= 1 and sizes == sorted(sizes, reverse=True)


def test_the_portable_scenario_is_the_scenario_with_its_base_and_overrides(tmp_path):
    overrides = ["swarm.h_alpha_m=750", "agent.control_rate_hz=10"]
    text, files = portable_scenario(CONFIG / "sitl_headon.toml", overrides)
    assert files == {}
    (tmp_path / "scenario.toml").write_text(text)
    here, there = load_scenario(CONFIG / "sitl_headon.toml", overrides), load_scenario(tmp_path / "scenario.toml")
    assert there.name == here.name and there.geometry == here.geometry and there.sections == here.sections
    assert [(v.id, v.initial_position_m, v.params) for v in there.vehicles] == \
           [(v.id, v.initial_position_m, v.params) for v in here.vehicles]


def test_the_portable_scenario_carries_its_mission_files(tmp_path):
    config = CONFIG / "sitl_headon_missions.toml"
    text, files = portable_scenario(config, [])
    assert files and all(name.startswith(f"{MISSION_DIR}/") for name in files)
    for name, content in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(content)
    (tmp_path / "scenario.toml").write_text(text)
    here, there = load_scenario(config), load_scenario(tmp_path / "scenario.toml")
    for t in (0.0, 100.0, 400.0):
        assert (here.tracks().evaluate(t)[0] == there.tracks().evaluate(t)[0]).all()
