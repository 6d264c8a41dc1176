"""The World's plain-Python forms (a few drones: motion figures, bearings and proximity, the Gramian step)
against the numpy forms of core, bit for bit."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines.world import (LISTS_MAX_N, World, bearings_proximity_lists, gramian_step_lists,
                                          min_pair_distance_lists, motion_lists, motion_numpy, proximity_all_pairs)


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


def _hex(rows):
    return [[float(x).hex() for x in r] for r in rows]


@pytest.mark.parametrize("einsum_order", [True, False])
def test_bearings_and_proximity_lists_equal_the_numpy_forms_bit_for_bit(einsum_order, monkeypatch):
    """Both forms: plain floats in einsum's order, and numpy's einsum where that order does not hold."""
    if einsum_order:
        assert B.einsum3_order_holds()
    else:
        monkeypatch.setattr(B, "_EINSUM3_ORDER", False)
    rng = np.random.default_rng(4)
    for trial in range(300):
        n = int(rng.integers(2, LISTS_MAX_N))
        p = rng.standard_normal((n, 3)) * 10.0 ** rng.integers(-3, 2, size=(n, 1)) + rng.normal(size=3) * 50
        r_prox = float(rng.uniform(0.1, 3.0))
        if trial % 4 == 0 and n > 2:     # pairs on the radius and just inside it; equal coordinates (exact 0)
            p[1] = p[0] + np.array([r_prox, 0.0, 0.0])
            p[2] = p[0] + np.array([0.0, np.nextafter(r_prox, 0.0), 0.0])
        edges = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.6] or [(0, 1)])
        beta, prox = bearings_proximity_lists(p, [(int(i), int(j)) for i, j in edges], r_prox)
        assert _hex(beta) == _hex(B.bearings(p, edges)[0].tolist())
        ref = proximity_all_pairs(p, r_prox)
        assert [ids for ids, _ in prox] == [ids for ids, _ in ref]
        assert [_hex(rel) for _, rel in prox] == [_hex(rel) for _, rel in ref]


def test_gramian_step_lists_equals_the_numpy_step_bit_for_bit():
    rng = np.random.default_rng(5)
    for trial in range(100):
        m = int(rng.integers(1, 8))
        W = GR.initial_blocks(m, float(rng.uniform(0.01, 2.0)))
        Wl = W.reshape(-1, 9).tolist()
        rho, dt = float(rng.uniform(0.0, 2.0)), float(rng.choice([0.01, 0.02, 0.1]))
        for _ in range(20):
            beta = rng.standard_normal((m, 3)) * 10.0 ** rng.integers(-3, 1, size=(m, 1))
            beta /= np.linalg.norm(beta, axis=1, keepdims=True)
            if trial % 5 == 0:
                beta[0] = [0.0, 0.0, 1.0]                  # exact zeros: the sign of 0 - 0
            W = W + dt * GR.blocks_rate(W, B.projectors(beta), rho)
            Wl = gramian_step_lists(Wl, beta.tolist(), rho, dt)
            assert np.array(Wl).reshape(-1, 3, 3).tobytes() == W.tobytes()


@pytest.mark.parametrize("vehicle", ["integrator", "lag"])
def test_world_lists_path_equals_its_numpy_path(vehicle):
    """A World on the plain-Python path and one forced onto the numpy path, under the same commands: the same
    measurements (arrays or lists), Gramian and metrics, number for number."""
    P = Params(duration=1.0, vehicle=vehicle)
    g = make_graph("cycle", P.n)
    fast, plain = World(g, P, 3), World(g, P, 3)
    assert fast._lists
    plain._lists, plain._Wl = False, None
    rng = np.random.default_rng(6)
    for step in range(40):
        for i in range(P.n):
            a, b = fast.measurements(i), plain.measurements(i)
            lists = fast.measurements(i, arrays=False)
            assert a.neighbor_ids == b.neighbor_ids == lists.neighbor_ids and a.prox_ids == b.prox_ids
            for f in ("bearings", "prox_rel", "applied_velocity"):
                assert getattr(a, f).tobytes() == getattr(b, f).tobytes()
                assert np.array(getattr(lists, f)).reshape(getattr(a, f).shape).tobytes() == getattr(a, f).tobytes()
            if vehicle == "lag":
                assert a.prox_rel_v.tobytes() == b.prox_rel_v.tobytes()
        if step % 10 == 0:
            p_hat = fast.p + 0.1
            assert fast.metrics(p_hat) == plain.metrics(p_hat)
        u = rng.normal(size=(P.n, 3)) * 2.0
        fast.step(u)
        plain.step(u)
        assert fast.W.tobytes() == plain.W.tobytes() and fast.p.tobytes() == plain.p.tobytes()
