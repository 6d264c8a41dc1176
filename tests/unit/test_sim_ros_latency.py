"""Answer latency of the simulator node (used and late answers), and the statistics in sim_result.json."""
import numpy as np

from bearing_as_sim.ros.latency import Latency, histogram, stats


def test_lockstep_counts_only_used_answers_and_forgets_closed_steps():
    lat = Latency(late_window=0)
    lat.sent(0, 1.0)
    lat.step(0, 1.25, due=0, used=True)
    lat.step(0, 1.5, due=0, used=False)        # a repeat
    lat.closed(0)
    assert lat.published == {}
    lat.sent(1, 2.0)
    lat.step(0, 2.1, due=1, used=False)        # late: lockstep does not count it
    assert lat.samples == [0.25]


def test_realtime_counts_late_answers_within_the_window():
    lat = Latency(late_window=6)
    for k in range(10):
        lat.sent(k, float(k))
        lat.closed(k)
    assert sorted(lat.published) == [4, 5, 6, 7, 8, 9]
    lat.step(9, 9.5, due=9, used=True)
    lat.step(5, 9.5, due=9, used=False)        # late, still in the window
    lat.step(3, 9.5, due=9, used=False)        # too old
    lat.step(9, 9.6, due=9, used=False)        # a repeat of the due step is not late
    assert lat.samples == [0.5, 4.5]


def test_stats_and_histogram():
    assert stats([]) == {"count": 0, "mean": None, "p50": None, "p99": None, "max": None}
    ms = np.arange(1.0, 101.0)
    s = stats(ms)
    assert s["count"] == 100 and s["mean"] == 50.5 and s["max"] == 100.0
    assert s["p50"] == np.percentile(ms, 50) and s["p99"] == np.percentile(ms, 99)
    assert histogram([0, 49, 50, 51, 260], dt=0.02) == {0: 2, 1: 2, 5: 1}
