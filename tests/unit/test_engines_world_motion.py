"""The World's plain-Python motion figures (a few drones) against the numpy forms of core.metrics, bit for bit."""
import math

import numpy as np

from bearing_as_agent.core import metrics as MET
from bearing_as_sim.engines.world import LISTS_MAX_N, min_pair_distance_lists, motion_lists, motion_numpy


def test_motion_lists_equal_the_numpy_forms_bit_for_bit():
    rng = np.random.default_rng(3)
    for trial in range(400):
        n = int(rng.integers(2, LISTS_MAX_N))
        scale = 10.0 ** rng.integers(-6, 4, size=(n, 1))   # mixed magnitudes, where summation order shows
        v1, v0, p = (rng.standard_normal((n, 3)) * scale for _ in range(3))
        if trial % 7 == 0:
            v0 = v1.copy()                                   # no acceleration at all
        for dt in (0.01, 1.0):    # the flown acceleration; the command's change (distributed run, dt = 1)
            fast = motion_lists(v1.tolist(), v0.tolist(), dt)
            plain = motion_numpy(v1, v0, dt)
            assert [x.hex() for x in fast] == [x.hex() for x in plain]
        change = float(np.sqrt(np.max(np.sum((v1 - v0) ** 2, axis=1))))     # the distributed run's plain form
        assert motion_lists(v1.tolist(), v0.tolist(), 1.0)[0].hex() == change.hex()
        pairs = MET.pair_index(n)
        d = min_pair_distance_lists(p.tolist(), list(zip(pairs[0].tolist(), pairs[1].tolist())))
        assert d.hex() == float(MET.min_pair_distance(p, pairs)).hex()


def test_non_finite_motion_falls_back_to_numpy():
    v1 = np.array([[1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    v0 = np.zeros((2, 3))
    fast, plain = motion_lists(v1.tolist(), v0.tolist(), 0.1), motion_numpy(v1, v0, 0.1)
    assert all(math.isnan(a) == math.isnan(b) and (math.isnan(a) or a == b) for a, b in zip(fast, plain))
    assert math.isnan(fast[0]) and math.isnan(fast[2])
    p = [[0.0, 0.0, 0.0], [math.inf, 0.0, 0.0], [1.0, 0.0, 0.0]]
    assert min_pair_distance_lists(p, [(0, 1), (0, 2), (1, 2)]) == 1.0
