"""NeighbourTable: ordering, range, and the silent-peer failsafe (ghosts)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_agent.messages import PeerState, PeerStatus
from swarm_agent.core.neighbours import NeighbourTable, check_ghost_margin, ghost_margin_m
from swarm_agent.core.params import SwarmGeometry

OWN = 1
R = 500.0


def state(vid=2, seq=1, pos=(100.0, 0.0), aux=(110.0, 5.0), t=None):
    return PeerState(vid, seq, float(seq) if t is None else t, pos, aux, 0.0, 20.0)


def table(**kw):
    return NeighbourTable(OWN, R, **kw)


def test_highest_seq_wins():
    tab = table()
    assert tab.update(state(seq=5, aux=(1.0, 1.0)), 0.0)
    assert not tab.update(state(seq=4, aux=(2.0, 2.0)), 0.01)  # older
    assert not tab.update(state(seq=5, aux=(3.0, 3.0)), 0.02)  # duplicate
    view = tab.neighbours(0.03, (0.0, 0.0))
    np.testing.assert_array_equal(view.aux_position_m, [[1.0, 1.0]])
    assert tab.stats()["old_seq"] == 2
    assert tab.update(state(seq=6, aux=(4.0, 4.0)), 0.04)
    np.testing.assert_array_equal(tab.neighbours(0.05, (0.0, 0.0)).aux_position_m, [[4.0, 4.0]])


def test_own_id_rejected():
    tab = table()
    assert not tab.update(state(vid=OWN), 0.0)
    assert tab.stats()["own_id"] == 1
    assert len(tab.neighbours(0.0, (0.0, 0.0))) == 0


def test_range_limit():
    tab = table()
    tab.update(state(seq=1, pos=(R + 1.0, 0.0), aux=(R - 50.0, 0.0)), 0.0)  # vehicle beyond R
    assert len(tab.neighbours(0.0, (0.0, 0.0))) == 0
    assert tab.known_ids() == [2]  # kept, just not in view
    tab.update(state(seq=2, pos=(R - 1.0, 0.0)), 0.1)
    view = tab.neighbours(0.1, (0.0, 0.0))
    assert view.vehicle_ids.tolist() == [2]
    # or we move towards it
    tab.update(state(seq=3, pos=(R + 1.0, 0.0)), 0.2)
    assert len(tab.neighbours(0.2, (0.0, 0.0))) == 0
    assert len(tab.neighbours(0.2, (2.0, 0.0))) == 1


def test_view_arrays_and_shapes():
    tab = table()
    empty = tab.neighbours(0.0, (0.0, 0.0))
    assert empty.aux_position_m.shape == (0, 2) and empty.vehicle_ids.shape == (0,)
    tab.update(state(vid=7, seq=1, pos=(10.0, 0.0), aux=(11.0, 0.0)), 0.0)
    tab.update(state(vid=3, seq=1, pos=(20.0, 0.0), aux=(21.0, 0.0)), 0.1)
    view = tab.neighbours(0.2, np.array([0.0, 0.0]))
    assert view.vehicle_ids.tolist() == [3, 7]  # sorted by id
    np.testing.assert_allclose(view.aux_position_m, [[21.0, 0.0], [11.0, 0.0]])
    np.testing.assert_allclose(view.ages_s, [0.1, 0.2])
    assert view.ghost.tolist() == [False, False]
    assert view.aux_position_m.shape == (2, 2) and view.ghost.dtype == bool


def test_stale_becomes_ghost_at_last_vehicle_position():
    tab = table(stale_after_s=0.5)
    tab.update(state(seq=1, pos=(100.0, 50.0), aux=(130.0, 60.0)), 10.0)
    view = tab.neighbours(10.5, (0.0, 0.0))  # exactly stale_after_s: still fresh
    assert view.ghost.tolist() == [False]
    np.testing.assert_array_equal(view.aux_position_m, [[130.0, 60.0]])
    view = tab.neighbours(10.51, (0.0, 0.0))
    assert view.ghost.tolist() == [True]
    np.testing.assert_array_equal(view.aux_position_m, [[100.0, 50.0]])  # vehicle, not aux
    assert view.ages_s[0] == pytest.approx(0.51)
    assert tab.stats()["ghost_transitions"] == 1
    tab.neighbours(11.0, (0.0, 0.0))
    assert tab.stats()["ghost_transitions"] == 1  # counted once per transition


def test_departed_becomes_ghost_immediately():
    tab = table()
    tab.update(state(seq=1, pos=(100.0, 50.0), aux=(130.0, 60.0)), 0.0)
    tab.departed(2, 0.01)
    view = tab.neighbours(0.02, (0.0, 0.0))  # far from stale
    assert view.ghost.tolist() == [True]
    np.testing.assert_array_equal(view.aux_position_m, [[100.0, 50.0]])
    assert tab.stats()["ghost_transitions"] == 1
    assert tab.stats()["ghosts"] == 1


def test_departed_unknown_peer_is_only_counted():
    tab = table()
    tab.departed(9, 0.0)
    tab.departed(OWN, 0.0)
    assert len(tab.neighbours(0.0, (0.0, 0.0))) == 0
    assert tab.stats()["departures_unknown"] == 1


def test_ghost_never_dropped_after_hours():
    tab = table()
    tab.update(state(seq=1, pos=(100.0, 50.0)), 0.0)
    hours = 6 * 3600.0
    view = tab.neighbours(hours, (0.0, 0.0))
    assert view.vehicle_ids.tolist() == [2]
    assert view.ghost.tolist() == [True]
    assert view.ages_s[0] == pytest.approx(hours)
    np.testing.assert_array_equal(view.aux_position_m, [[100.0, 50.0]])


def test_ghost_revived_by_fresh_message():
    tab = table()
    tab.update(state(seq=1, pos=(100.0, 50.0), aux=(130.0, 60.0)), 0.0)
    assert tab.neighbours(5.0, (0.0, 0.0)).ghost.tolist() == [True]
    assert not tab.update(state(seq=1), 5.1)  # the same old message again does not revive
    assert tab.neighbours(5.2, (0.0, 0.0)).ghost.tolist() == [True]
    assert tab.update(state(seq=2, pos=(120.0, 50.0), aux=(140.0, 55.0)), 5.3)
    view = tab.neighbours(5.4, (0.0, 0.0))
    assert view.ghost.tolist() == [False]
    np.testing.assert_array_equal(view.aux_position_m, [[140.0, 55.0]])
    assert tab.stats()["revived"] == 1


@pytest.mark.parametrize("flag", [PeerStatus.TELEMETRY_STALE, PeerStatus.AUTOPILOT_LINK_LOST])
def test_peer_flagging_its_aux_unfollowed_is_a_ghost(flag):
    tab = table()
    tab.update(state(seq=1, pos=(100.0, 50.0), aux=(130.0, 60.0)), 0.0)
    flagged = PeerState(2, 2, 2.0, (101.0, 50.0), (130.0, 60.0), 0.0, 20.0, flag | PeerStatus.AVOIDING)
    assert tab.update(flagged, 0.1)
    view = tab.neighbours(0.15, (0.0, 0.0))  # fresh, but flagged
    assert view.ghost.tolist() == [True]
    np.testing.assert_array_equal(view.aux_position_m, [[101.0, 50.0]])
    assert tab.stats()["ghost_transitions"] == 1
    tab.update(state(seq=3, pos=(102.0, 50.0), aux=(131.0, 60.0)), 0.2)  # nominal again
    view = tab.neighbours(0.25, (0.0, 0.0))
    assert view.ghost.tolist() == [False]
    np.testing.assert_array_equal(view.aux_position_m, [[131.0, 60.0]])
    assert tab.stats()["revived"] == 1


def test_departed_peer_restarting_with_low_seq_is_accepted():
    tab = table()
    tab.update(state(seq=900, t=90.0, aux=(1.0, 1.0)), 0.0)
    tab.departed(2, 1.0)
    assert not tab.update(state(seq=3, t=80.0, aux=(2.0, 2.0)), 1.1)  # late message from before
    assert tab.update(state(seq=1, t=95.0, aux=(3.0, 3.0)), 1.2)  # new agent instance
    view = tab.neighbours(1.3, (0.0, 0.0))
    assert view.ghost.tolist() == [False]
    np.testing.assert_array_equal(view.aux_position_m, [[3.0, 3.0]])
    assert tab.stats()["restarts"] == 1


GEOMETRY = SwarmGeometry.with_defaults(comm_range_m=1000.0, safe_distance_m=20.0, max_r_b_m=100.0)  # r_alpha = 220


def test_the_ghost_margin_is_what_r_alpha_leaves_beyond_r_and_the_largest_r_b():
    assert ghost_margin_m(GEOMETRY, 100.0) == pytest.approx(220.0 - 20.0 - 100.0)


@pytest.mark.parametrize("speed, lapse, period, turn, loiter, warned", [
    (20.0, 3.0, 1.0, 10.0, 20.0, False),  # 20 x 4 + 20 = 100 m: on the margin
    (20.0, 3.0, 1.0, 10.0, 21.0, True),  # the loiter
    (20.0, 3.0, 1.0, 10.5, 20.0, True),  # the turn back: 2 x 10.5 m
    (20.0, 3.0, 1.1, 10.0, 20.0, True),  # the reposition period
    (0.0, 0.0, 0.0, 10.0, 101.0, True),  # the loiter alone
])
def test_a_silent_aircraft_that_could_stray_beyond_the_margin_is_warned_of(speed, lapse, period, turn, loiter, warned):
    out = check_ghost_margin(GEOMETRY, 100.0, "vehicles[id=3]", speed, lapse, period, loiter, turn)
    assert bool(out) is warned
    if warned:
        assert out[0].rule == "ghost_margin" and out[0].severity == "warn"
        assert out[0].message.startswith("vehicles[id=3]: ")


@pytest.mark.parametrize("bad", [{"lapse_s": -1.0}, {"speed_m_s": math.nan}, {"loiter_radius_m": math.nan},
                                 {"reposition_period_s": -1.0}])
def test_a_ghost_margin_that_cannot_be_checked_is_warned_of_naming_the_value(bad):
    args = {"speed_m_s": 20.0, "lapse_s": 3.0, "reposition_period_s": 1.0, "loiter_radius_m": 40.0,
            "turn_radius_m": 10.0, **bad}
    (out,) = check_ghost_margin(GEOMETRY, 100.0, "v", **args)
    assert out.severity == "warn" and f"{next(iter(bad))} = " in out.message and "cannot be checked" in out.message


def test_a_hold_that_never_lapses_strays_without_bound():
    (out,) = check_ghost_margin(GEOMETRY, 100.0, "v", 20.0, math.inf, 1.0, 40.0, 10.0)
    assert "= inf m from its ghost point" in out.message


coord = st.floats(-2000.0, 2000.0, allow_nan=False)
event = st.tuples(
    st.sampled_from(["update", "update", "update", "departed"]),
    st.integers(1, 6),  # vehicle id; 1 is ours
    st.integers(0, 20),  # seq
    st.tuples(coord, coord),  # vehicle position
    st.tuples(coord, coord),  # aux position
    st.floats(0.0, 2.0),  # time step
    st.sampled_from([PeerStatus.NOMINAL, PeerStatus.AVOIDING, PeerStatus.TELEMETRY_STALE,
                     PeerStatus.AUTOPILOT_LINK_LOST, PeerStatus.NOT_COMMANDING]),
)


@settings(max_examples=200, deadline=None)
@given(events=st.lists(event, max_size=40), own=st.tuples(coord, coord))
def test_view_never_has_own_id_or_peer_beyond_range(events, own):
    tab = table()
    now = 0.0
    for kind, vid, seq, pos, aux, dt, status in events:
        now += dt
        if kind == "update":
            tab.update(PeerState(vid, seq, now, pos, aux, 0.0, 20.0, status), now)
        else:
            tab.departed(vid, now)
        view = tab.neighbours(now, own)
        assert OWN not in view.vehicle_ids.tolist()
        assert len(set(view.vehicle_ids.tolist())) == len(view)
        dist = np.hypot(view.position_m[:, 0] - own[0], view.position_m[:, 1] - own[1])
        assert np.all(dist <= R)
        # ghosts sit at their vehicle position; ages are never negative
        np.testing.assert_array_equal(view.aux_position_m[view.ghost], view.position_m[view.ghost])
        assert np.all(view.ages_s >= 0.0)
