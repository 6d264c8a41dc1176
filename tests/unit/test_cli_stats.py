"""The experiment's statistics: the summary entry of one (graph, method)."""
from __future__ import annotations

import numpy as np
import pytest

from bearing_as_sim.cli import stats


def test_summarize_required_and_present_extra_stats():
    res = {k: np.array([1.0, 3.0]) for k in stats.REQUIRED_STATS}
    res["tie_fraction"] = np.array([0.0, 0.5])
    m = stats.summarize(res)
    assert set(m) == {"runs", *stats.REQUIRED_STATS, "tie_fraction"} and m["runs"] == 2
    assert m["peak_speed"]["mean"] == 2.0 and m["peak_speed"]["std"] == pytest.approx(np.sqrt(2.0))


def test_non_finite_statistics_are_null():
    assert stats.stat([np.nan]) == {"mean": None, "std": None}
    assert stats.summarize_all({"g": {"as": {k: np.ones(1) for k in stats.REQUIRED_STATS}}})["g"]["as"]["runs"] == 1
