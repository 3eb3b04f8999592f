"""ADS-B traffic beside the peers (``swarm_agent/core/traffic.py``): what is kept, predicted and dropped."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from swarm_agent.config.errors import ConfigError
from swarm_agent.core.traffic import TrafficSettings, TrafficTable
from swarm_agent.messages import TrafficReport

OWN = (0.0, 0.0)
OWN_ALTITUDE_M = 684.0  # the swarm's 100 m above an origin at 584 m


def _report(address=0xA1B2C3, time_s=100.0, position=(500.0, 0.0), altitude=OWN_ALTITUDE_M, velocity=(-20.0, 0.0)):
    return TrafficReport(address, time_s, position, altitude, velocity, 0.0, 1)


def _table(**settings):
    return TrafficTable(TrafficSettings(**settings), member_addresses={0xC0FFEE})


def test_a_track_is_predicted_forward_at_its_reported_velocity():
    table = _table()
    assert table.offer(_report(), 100.5, OWN, OWN_ALTITUDE_M) is None
    view = table.intruders(102.0)
    assert view.icao_address.tolist() == [0xA1B2C3]
    assert view.position_m.tolist() == [[460.0, 0.0]]  # 2 s at 20 m/s westward
    assert view.age_s.tolist() == [2.0] and view.velocity_known.tolist() == [True]


def test_a_track_without_a_velocity_stays_where_it_was_reported():
    table = _table()
    table.offer(_report(velocity=None), 100.0, OWN)
    view = table.intruders(103.0)
    assert view.position_m.tolist() == [[500.0, 0.0]] and view.velocity_known.tolist() == [False]


def test_a_track_is_dropped_max_age_after_its_last_report():
    table = _table(max_age_s=5.0)
    table.offer(_report(time_s=100.0), 100.0, OWN)
    assert len(table.intruders(105.0).icao_address) == 1
    assert len(table.intruders(105.01).icao_address) == 0


def test_a_table_without_tracks_gives_an_empty_view_of_the_shapes_a_full_one_has():
    table = _table(max_age_s=5.0)
    table.offer(_report(time_s=100.0), 100.0, OWN)
    full, empty = table.intruders(101.0), table.intruders(200.0)
    for field in full._fields:
        assert getattr(empty, field).shape[1:] == getattr(full, field).shape[1:], field
        assert getattr(empty, field).dtype == getattr(full, field).dtype, field
        assert len(getattr(empty, field)) == 0 and not getattr(empty, field).flags.writeable, field


def test_a_newer_report_replaces_the_track_and_an_older_one_is_refused():
    table = _table()
    table.offer(_report(time_s=100.0), 100.0, OWN)
    assert table.offer(_report(time_s=101.0, position=(480.0, 0.0)), 101.0, OWN) is None
    assert table.offer(_report(time_s=100.5), 101.0, OWN) == "traffic_old"
    assert table.intruders(101.0).position_m.tolist() == [[480.0, 0.0]]


@pytest.mark.parametrize("report, reason", [
    (_report(address=0xC0FFEE), "traffic_member"),  # our own ADS-B out, or a peer's
    (_report(time_s=94.0), "traffic_stale"),
    (_report(velocity=(400.0, 0.0)), "traffic_speed"),
    (_report(altitude=OWN_ALTITUDE_M + 151.0), "traffic_altitude"),
    (_report(altitude=OWN_ALTITUDE_M - 151.0), "traffic_altitude"),
    (_report(position=(1005.0, 3.0)), "traffic_at_peer"),  # where peer 2 is, under another address
])
def test_a_report_not_to_believe_or_not_to_avoid_is_dropped_and_counted_by_reason(report, reason):
    table = _table()
    assert table.offer(report, 100.0, OWN, OWN_ALTITUDE_M, {2: (1000.0, 0.0)}) == reason
    assert table.dropped == {reason: 1} and not table.tracks


def test_without_an_altitude_a_report_is_kept_whatever_the_band():
    table = _table()
    assert table.offer(_report(altitude=None), 100.0, OWN, OWN_ALTITUDE_M) is None
    assert table.offer(_report(address=1, altitude=5000.0), 100.0, OWN, None) is None


@given(st.lists(st.tuples(st.integers(1, 0xFFFFFF), st.floats(0.0, 20_000.0)), max_size=200))
def test_a_flood_of_addresses_keeps_the_nearest_and_counts_the_rest(flood):
    table = _table(max_tracks=5)
    for address, east in flood:
        table.offer(_report(address=address, position=(east, 0.0), velocity=(0.0, 0.0)), 100.0, OWN)
    first = {}
    for address, east in flood:
        first.setdefault(address, east)  # an address's later reports are no newer: refused, "traffic_old"
    assert len(table.tracks) == min(5, len(first))
    left_out = [east for address, east in first.items() if address not in table.tracks]
    assert max((t.position_m[0] for t in table.tracks.values()), default=0.0) <= min(left_out, default=float("inf"))
    assert sum(table.dropped.values()) + len(table.tracks) == len(flood)  # an evicted track is counted in its place


@pytest.mark.parametrize("field, value, rule", [
    ("altitude_band_m", 0.0, "positive"),
    ("max_age_s", float("nan"), "positive"),
    ("max_speed_m_s", -1.0, "positive"),
    ("peer_match_m", "10", "positive"),
    ("max_tracks", 0, "max_tracks"),
    ("max_tracks", 2.5, "max_tracks"),
])
def test_a_wrong_traffic_setting_is_refused_naming_it_and_its_rule(field, value, rule):
    with pytest.raises(ConfigError) as exc:
        TrafficSettings.from_dict({field: value})
    assert [(v.rule, f"traffic.{field}" in v.message) for v in exc.value.violations] == [(rule, True)]
