"""The control loop's measure of the autopilot clock's rate (TickTimer.speedup)."""

from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.timing import SPEEDUP_SPAN_S, TickTimer

PERIOD_S = 0.05  # autopilot seconds between positions (20 Hz)


def _fly(timer: TickTimer, speedup: float, wall_s: float, seconds: float, delays_s=()) -> float:
    """Samples every PERIOD_S of autopilot time at ``speedup``, each read after its delay."""
    steps = int(seconds * speedup / PERIOD_S)
    for k in range(steps):
        wall_s += PERIOD_S / speedup
        timer.observe_clock(PERIOD_S, wall_s + (delays_s[k % len(delays_s)] if delays_s else 0.0))
    return wall_s


def test_the_rate_is_one_until_a_first_span_is_measured():
    timer = TickTimer(PERIOD_S)
    _fly(timer, 10.0, 0.0, 0.5 * SPEEDUP_SPAN_S)
    assert timer.speedup == 1.0


def test_a_steady_stream_gives_its_speedup():
    timer = TickTimer(PERIOD_S)
    _fly(timer, 10.0, 0.0, 5.0)
    assert abs(timer.speedup - 10.0) < 0.2


def test_a_burst_split_between_two_reads_does_not_inflate_the_rate():
    timer = TickTimer(PERIOD_S)
    wall = _fly(timer, 10.0, 0.0, 3.0)
    for _ in range(20):  # two steps' positions read 0.1 ms apart, twenty times over
        wall += 2 * PERIOD_S / 10.0
        timer.observe_clock(PERIOD_S, wall)
        timer.observe_clock(PERIOD_S, wall + 1e-4)
    assert abs(timer.speedup - 10.0) < 1.5


def test_a_frozen_reader_measures_the_same_rate_after_it_is_let_go():
    timer = TickTimer(PERIOD_S)
    wall = _fly(timer, 10.0, 0.0, 3.0)
    timer.observe_clock(20.0, wall + 2.0)  # 2 wall seconds frozen: 20 s of the autopilot's time
    wall = _fly(timer, 10.0, wall + 2.0, 3.0)
    assert abs(timer.speedup - 10.0) < 0.5


@given(st.floats(0.5, 50.0), st.lists(st.floats(0.0, 0.02), min_size=1, max_size=20))
def test_reading_delays_of_a_tick_or_less_keep_the_rate_within_a_few_percent(speedup, delays):
    timer = TickTimer(PERIOD_S)
    _fly(timer, speedup, 0.0, 6.0, delays)
    assert abs(timer.speedup - speedup) <= 0.05 * speedup
