"""Attacks on a running swarm: a rogue session attached to its router (``swarm-sim run
--zenoh-router``) sends forged, tampered, replayed, out-of-window and flooding states.

What must hold: no forged state reaches a controller (an agent delivers at most as many states
of a peer as that peer published), and the aircraft never come closer than r. Under the
forged, tampered, replayed and out-of-window states also: the aircraft fly the unattacked run's
trajectories (within half the safe distance, against run-to-run differences of 1-3 m on this
machine). How often the loop ticks under attack is a measurement of the machine, not asserted
here: docs/security.md, "Attacks, measured".

The floods of 10,000 states a second are held to what the defences decide, not to the loop's
rate: Zenoh's receive path costs about 70 us of CPU per sample in every session that receives
it, so on this one 2-core machine the flood alone costs each receiving session most of a core
before any of our code sees it, and the rogue and the router share the cores with the swarm
(measured on a quiet machine: docs/security.md, "Attacks, measured")."""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest
import zenoh

from sim_bridge.swarm.launcher import SwarmRun
from sim_bridge.swarm.options import SwarmOptions
from swarm_agent.config.scenario import load_scenario
from swarm_agent.messages import PEER_STATE_SIZE
from swarm_agent.security.tls import client_tls
from tests.conftest import SMALL_SWARM_LEAD_S
from tests.sim_bridge.rogue import Rogue
from tests.sim_bridge.swarm.test_swarm_run import headon_variant

pytestmark = pytest.mark.slow

DURATION_S = 30.0
SPEEDUP = 5.0
SAFE_DISTANCE_M = 20.0  # config/sitl_headon.toml
SAME_FLIGHT_M = 10.0
FLOOD_HZ = 10_000.0
FLOOD_OVER_GENUINE = 20  # a flood sends at least this many states per genuine one the swarm published


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Flight:
    def __init__(self, truth, agents, rogue: Rogue | None = None, recorder_dropped=None):
        self.truth, self.agents = truth, agents
        self.recorder_dropped = recorder_dropped or {}  # what the launcher's observer refused to record
        self.rogue_sent = rogue and rogue.sent
        self.rogue_sent_to = rogue and rogue.sent_to

    def track(self, vid: int, times: np.ndarray) -> np.ndarray:
        t = self.truth[vid]
        return np.c_[np.interp(times, t[:, 0], t[:, 1]), np.interp(times, t[:, 0], t[:, 2])]

    def min_separation_m(self) -> float:
        times = np.linspace(0.0, DURATION_S - 1.0, 600)
        return float(np.hypot(*(self.track(1, times) - self.track(2, times)).T).min())

    def largest_difference_m(self, other: "Flight") -> float:
        times = np.linspace(0.0, DURATION_S - 1.0, 600)
        return max(float(np.hypot(*(self.track(v, times) - other.track(v, times)).T).max()) for v in (1, 2))


def fly(tmp_path, name: str, proto: str = "tcp", attack=None, rate_hz: float = 0.0, rogue_as: str | None = None):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=DURATION_S)
    endpoint = f"{proto}/127.0.0.1:{_free_port()}"
    # the default lead, not the tests' small one: flights compared to each other must every one
    # be up before its epoch, or an agent that starts late flies another flight
    run = SwarmRun(config, load_scenario(config), SwarmOptions(out_dir=tmp_path / name, speedup=SPEEDUP,
                                                               progress=False, zenoh_router=endpoint))
    rogue = None
    with run:
        run.start()
        if attack is not None:
            extra = client_tls(run._keys_dir, rogue_as) if rogue_as else None
            rogue = Rogue(endpoint, run.swarm_id, extra)
        run.wait_ready()
        if rogue is not None:
            rogue.start(attack, rate_hz)
        try:
            run.fly()
        finally:
            if rogue is not None:
                rogue.close()
        truth = {vid: np.array([(t.sim_time_s, t.east_m, t.north_m) for t in samples])
                 for vid, samples in run.observer.truth().items()}
        recorder_dropped = dict(run.observer.dropped)
    agents = {vid: json.loads((tmp_path / name / "logs" / f"agent-{vid}.json").read_text()) for vid in (1, 2)}
    return Flight(truth, agents, rogue, recorder_dropped)


@pytest.fixture(scope="module")
def unattacked(tmp_path_factory):
    return fly(tmp_path_factory.mktemp("unattacked"), "run")


def _assert_nothing_forged_reached_a_controller(flight: Flight) -> None:
    for vid, other in ((1, 2), (2, 1)):
        assert flight.agents[vid]["peers"]["delivered"] <= flight.agents[other]["peers"]["published"]


def _assert_it_was_a_flood(flight: Flight) -> None:
    genuine = sum(flight.agents[vid]["peers"]["published"] for vid in (1, 2))
    assert sum(flight.rogue_sent.values()) > FLOOD_OVER_GENUINE * genuine


def _dropped(flight: Flight, vid: int) -> dict[str, int]:
    return {reason: n for reason, n in flight.agents[vid]["peers"]["dropped"].items() if n}


def _other_aux(rogue: Rogue, vid: int) -> tuple[float, float]:
    """Where the victim's own auxiliary is: a forged neighbour there would push it hardest."""
    data = rogue.genuine(3 - vid)
    if data is None:
        return (0.0, 0.0)
    from swarm_agent.messages import decode_peer_state

    return decode_peer_state(data[:PEER_STATE_SIZE]).aux_position_m


def _mixed(rogue: Rogue, i: int) -> None:
    vid = 1 + i % 2
    kind = (i // 2) % 4
    if kind == 0:
        rogue.put(vid, rogue.forged(vid, _other_aux(rogue, vid)), "forged")
    elif kind == 1:
        rogue.put(vid, rogue.tampered(vid, _other_aux(rogue, vid)), "tampered")
    elif kind == 2:
        rogue.put(vid, rogue.genuine(vid, age_s=0.1), "replayed")
    else:
        rogue.put(vid, rogue.genuine(vid, age_s=3.0 / SPEEDUP * 2), "out_of_window")  # 6 s of swarm time old


def test_forged_tampered_replayed_and_out_of_window_states_are_dropped_and_the_flight_is_unchanged(
        tmp_path, unattacked):
    attacked = fly(tmp_path, "run", attack=_mixed, rate_hz=400.0)
    assert min(attacked.rogue_sent[k] for k in ("forged", "tampered", "replayed", "out_of_window")) > 100
    for vid, other in ((1, 2), (2, 1)):
        dropped = _dropped(attacked, vid)
        # a tampered copy of a state already taken is refused as a replay, before its signature is checked
        assert dropped["bad_signature"] > 0 and dropped["replayed"] > 100 and dropped["out_of_window"] > 100
        assert dropped["own_id"] >= 0.9 * attacked.rogue_sent_to[vid]  # its own id, from elsewhere
        refused = sum(n for reason, n in dropped.items() if reason != "own_id")
        assert refused >= 0.9 * attacked.rogue_sent_to[other]
    _assert_nothing_forged_reached_a_controller(attacked)
    assert attacked.recorder_dropped["bad_signature"] > 0  # through a router the record is checked too
    assert attacked.largest_difference_m(unattacked) < SAME_FLIGHT_M
    assert attacked.min_separation_m() > SAFE_DISTANCE_M


def _junk(rogue: Rogue, i: int) -> None:
    """What costs no signature check: unsigned, unknown, stale forgeries, random bytes."""
    vid = 1 + i % 2
    kind = i % 4
    if kind == 0:
        state = rogue.genuine(vid)
        rogue.put(vid, state and state[:PEER_STATE_SIZE], "unsigned")
    elif kind == 1:
        rogue.put(vid, rogue.forged(vid, (0.0, 0.0), time_shift_s=-100.0), "stale")
    elif kind == 2:
        rogue.put(vid, os.urandom(124), "random")
    else:
        forged = rogue.forged(vid, (0.0, 0.0))
        rogue.put(vid, forged and forged[:8] + (9).to_bytes(4, "little") + forged[12:], "unknown_vehicle")


def test_a_flood_of_10000_junk_states_a_second_is_dropped_without_a_signature_check(tmp_path):
    attacked = fly(tmp_path, "run", attack=_junk, rate_hz=FLOOD_HZ)
    _assert_it_was_a_flood(attacked)
    for vid in (1, 2):
        dropped = _dropped(attacked, vid)
        assert sum(dropped.values()) > 0.5 * sum(attacked.rogue_sent.values())
        assert dropped.get("bad_signature", 0) == 0  # refused before any check: unsigned, unknown, stale, junk
    _assert_nothing_forged_reached_a_controller(attacked)
    assert attacked.min_separation_m() > SAFE_DISTANCE_M


def _imitate_2(rogue: Rogue, i: int) -> None:
    rogue.put(2, rogue.forged(2, _other_aux(rogue, 2), time_shift_s=0.001 * (i % 100)), "forged")


def test_a_flood_that_guesses_the_window_is_bounded_by_the_budget_and_never_reaches_a_controller(tmp_path):
    """On an open network the forger can at worst hide the vehicle it imitates: that vehicle is
    then a ghost to the others, which the separation argument covers."""
    attacked = fly(tmp_path, "run", attack=_imitate_2, rate_hz=FLOOD_HZ)
    _assert_it_was_a_flood(attacked)
    dropped = _dropped(attacked, 1)
    assert dropped["bad_signature"] > 0 and dropped["verify_budget"] > dropped["bad_signature"]
    _assert_nothing_forged_reached_a_controller(attacked)
    assert attacked.min_separation_m() > SAFE_DISTANCE_M


def test_behind_a_tls_router_a_session_without_credentials_is_refused(tmp_path):
    config = headon_variant(tmp_path, start_m=750.0, duration_s=2.0)
    endpoint = f"tls/127.0.0.1:{_free_port()}"
    run = SwarmRun(config, load_scenario(config), SwarmOptions(out_dir=tmp_path / "run", speedup=SPEEDUP,
                                                               progress=False, zenoh_router=endpoint,
                                                               lead_s=SMALL_SWARM_LEAD_S))
    with run:
        run.start()
        with pytest.raises(zenoh.ZError):
            Rogue(endpoint, run.swarm_id)
        with pytest.raises(zenoh.ZError):  # the authority's certificate alone is no credential
            Rogue(endpoint, run.swarm_id, {"transport/link/tls/root_ca_certificate": str(run._keys_dir / "ca.pem")})
        run.wait_ready()
        run.fly()


def test_behind_a_tls_router_a_ground_stations_imitating_flood_never_reaches_an_agent(tmp_path):
    attacked = fly(tmp_path, "run", proto="tls", attack=_imitate_2, rate_hz=FLOOD_HZ, rogue_as="ground-station")
    _assert_it_was_a_flood(attacked)
    refused = ("unsigned", "unknown_key", "revoked", "out_of_window", "replayed", "bad_signature", "verify_budget")
    for vid in (1, 2):  # superseded may be counted: an agent the busy machine held back drains several at once
        assert {reason: attacked.agents[vid]["peers"]["dropped"][reason] for reason in refused} == dict.fromkeys(refused, 0)
    _assert_nothing_forged_reached_a_controller(attacked)
    assert attacked.min_separation_m() > SAFE_DISTANCE_M
