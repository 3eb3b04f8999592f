"""StreamRateWatch: a position stream slower than asked is noticed on the autopilot's clock."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.stream_rate import StreamRateWatch


def _feed(watch: StreamRateWatch, rate_hz: float, seconds: float, t0: float = 0.0) -> list:
    verdicts = []
    n = int(seconds * rate_hz)
    for k in range(n + 1):
        verdict = watch.observe(1, t0 + k / rate_hz)
        if verdict is not None:
            verdicts.append(verdict)
    return verdicts


@given(st.floats(10.5, 100.0))
def test_a_stream_at_more_than_half_the_rate_asked_is_not_slow(rate_hz):
    verdicts = _feed(StreamRateWatch(20.0), rate_hz, 10.0)
    assert verdicts and not any(verdicts)


@given(st.floats(0.6, 9.5))
def test_a_stream_at_less_than_half_the_rate_asked_is_slow(rate_hz):
    verdicts = _feed(StreamRateWatch(20.0), rate_hz, 10.0)
    assert verdicts and all(verdicts)


def test_a_gap_in_the_stream_is_stale_telemetry_not_a_slow_stream():
    watch = StreamRateWatch(20.0)
    _feed(watch, 20.0, 1.5)
    after_gap = _feed(watch, 20.0, 5.0, t0=30.0)  # the gap restarted the window
    assert after_gap and not any(after_gap)


def test_samples_arriving_together_count_each():
    watch = StreamRateWatch(20.0)
    watch.observe(1, 0.0)
    verdicts = [watch.observe(4, 0.2 * k) for k in range(1, 11)]  # 20 Hz, read four at a time
    assert verdicts[-1] is False
