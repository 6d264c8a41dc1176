"""--graph rigid: k nearest neighbours in the desired formation, IBR there, bounded degree; rbr's limit."""
import numpy as np
import pytest

from bearing_as_agent.core import graphs as G
from bearing_as_agent.core import scenario as S
from bearing_as_agent.core.bearings import bearing_laplacian
from bearing_as_agent.core.params import Params


def _rank(graph, p):
    w = np.linalg.eigvalsh(bearing_laplacian(p[None], graph.edges, graph.n))[0]
    return int(np.sum(w > 1e-9 * max(w[-1], 1.0)))


@pytest.mark.parametrize("n", [7, 8, 14, 28, 56, 112])
def test_rigid_is_ibr_at_the_formation_with_bounded_degree(n):
    p = S.desired_formation(Params(n=n))
    g = G.make_graph("rigid", n, positions=p)
    assert g.name == "rigid"
    assert _rank(g, p) == 3 * n - 4
    deg = np.array([len(nb) for nb in g.neighbors])
    assert deg.min() >= min(G.RIGID_K, n - 1)
    assert deg.max() <= 2 * G.RIGID_K          # independent of n
    # drone i is linked to its RIGID_K nearest drones
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    for i in range(n):
        nearest = np.argsort(d[i])[1:G.RIGID_K + 1]
        assert set(nearest.tolist()) <= set(g.neighbors[i])


def test_rigid_default_positions_give_the_same_graph_as_the_scaled_formation():
    for n in (7, 20, 112):
        a = G.make_graph("rigid", n)
        b = G.make_graph("rigid", n, positions=S.desired_formation(Params(n=n)))
        assert np.array_equal(a.edges, b.edges)


def test_rigid_that_fails_the_rank_test_is_an_error():
    # collinear formation: bearings are all parallel, no graph is bearing rigid there
    line = np.c_[np.arange(10.0), np.zeros(10), np.zeros(10)]
    with pytest.raises(G.GraphError, match="not bearing rigid"):
        G.rigid(10, line)


def test_rbr_at_seven_is_unchanged():
    g = G.rbr(7)
    ring = [(i, i + 1) for i in range(6)] + [(0, 6)]
    assert sorted(map(tuple, g.edges.tolist())) == sorted(ring + [(0, 3), (1, 5), (2, 6), (0, 4)])


def test_rbr_refuses_too_many_drones():
    with pytest.raises(G.GraphError, match="too large for graph 'rbr'"):
        G.rbr(G.RBR_MAX_N + 1)


def test_ibr_rank_of_line_and_cycle_is_short():
    p = S.desired_formation(Params())
    for g in (G.line(7), G.cycle(7)):
        assert G.ibr_rank(g, p) < 3 * 7 - 4
    assert G.ibr_rank(G.rbr(7), p) == 3 * 7 - 4
