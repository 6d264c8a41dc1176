"""World's proximity search (all pairs for a few drones, a k-d tree for many) equals the plain double loop,
drone for drone and number for number."""
import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines.world import World, proximity, proximity_all_pairs, proximity_kdtree


def plain_proximity(p, r_prox):
    """The definition, one pair at a time."""
    rel = p[None, :, :] - p[:, None, :]
    d2 = np.einsum("ijx,ijx->ij", rel, rel)
    out = []
    for i in range(len(p)):
        ids = [j for j in range(len(p)) if j != i and d2[i, j] < r_prox ** 2]
        out.append((tuple(ids), [rel[i, j].tolist() for j in ids]))
    return out


@pytest.mark.parametrize("n", [2, 7, 30, 112])
def test_kdtree_proximity_equals_all_pairs(n):
    rng = np.random.default_rng(n)
    for trial in range(20):
        p = rng.uniform(0, 3 + n ** (1 / 3), size=(n, 3))
        r = 2.0
        if trial % 2:   # pairs exactly on the radius and just inside / outside it
            p[1] = p[0] + np.array([r, 0.0, 0.0])
            if n > 2:
                p[2] = p[0] + np.array([0.0, np.nextafter(r, 0.0), 0.0])
        ref = plain_proximity(p, r)
        assert proximity_kdtree(p, r) == ref
        assert proximity_all_pairs(p, r) == ref
        assert proximity(p, r) == ref


def test_world_measurements_use_the_same_proximity():
    P = Params(n=28, duration=1.0)
    w = World(make_graph("rigid", 28), P, 0)
    ref = proximity_all_pairs(w.p, P.r_prox)
    for i in range(28):
        m = w.measurements(i)
        assert m.prox_ids == ref[i][0]
        assert np.array_equal(m.prox_rel, np.array(ref[i][1]).reshape(-1, 3))


def test_spectrum_is_computed_once_per_step(monkeypatch):
    import bearing_as_sim.engines.world as W
    P = Params(duration=1.0)
    w = World(make_graph("cycle", 7), P, 0)
    calls = []
    orig = W.GR.spectrum
    monkeypatch.setattr(W.GR, "spectrum", lambda *a: calls.append(1) or orig(*a))
    m1 = w.metrics()
    w.spectrum()
    assert len(calls) == 1
    w.step(np.zeros((7, 3)))
    m2 = w.metrics()
    assert len(calls) == 2
    assert m1["lambda4"] != m2["lambda4"]
