"""The clock-fault rule: our clock is off when every peer heard lately was beyond our window."""

from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.clock_watch import ClockWatch

RECENT_S = 0.5


def test_no_peer_heard_is_no_evidence_against_our_clock():
    assert not ClockWatch().faulted(10.0, RECENT_S)


def test_every_peer_heard_lately_beyond_the_window_is_a_clock_fault():
    watch = ClockWatch()
    watch.observe(2, False, 9.8)
    watch.observe(3, False, 9.9)
    assert watch.faulted(10.0, RECENT_S)


def test_one_peer_heard_lately_within_the_window_vouches_for_our_clock():
    watch = ClockWatch()
    watch.observe(2, False, 9.8)
    watch.observe(3, True, 9.9)
    assert not watch.faulted(10.0, RECENT_S)


def test_a_peer_heard_longer_ago_than_recent_counts_for_nothing():
    watch = ClockWatch()
    watch.observe(3, True, 9.0)
    watch.observe(2, False, 9.9)
    assert watch.faulted(10.0, RECENT_S)
    assert not watch.faulted(11.0, RECENT_S)  # and nobody heard lately is no fault


def test_a_peers_latest_verdict_replaces_its_earlier_one():
    watch = ClockWatch()
    watch.observe(2, False, 9.8)
    watch.observe(2, True, 9.9)
    assert not watch.faulted(10.0, RECENT_S)


@given(st.dictionaries(st.integers(1, 50), st.tuples(st.floats(0.0, 10.0), st.booleans()), min_size=1))
def test_the_fault_is_exactly_some_peer_heard_lately_and_none_of_those_within_the_window(latest):
    watch = ClockWatch()
    for vid, (at_s, in_window) in latest.items():
        watch.observe(vid, in_window, at_s)
    recent = [in_window for at_s, in_window in latest.values() if 10.0 - at_s <= RECENT_S]
    assert watch.faulted(10.0, RECENT_S) == (bool(recent) and not any(recent))
