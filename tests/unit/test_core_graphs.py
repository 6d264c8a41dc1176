"""Graphs: construction, parsing errors, connectivity, bearing rigidity (independent check: rank of the
bearing rigidity matrix B = diag(Pi_k / d_k) E3^T via SVD, not the code's eigvalsh of L_beta)."""
import numpy as np
import pytest

from bearing_as_agent.core import graphs as G


def rigidity_rank(edges, n, seed=7):
    rng = np.random.default_rng(seed)
    p = rng.standard_normal((n, 3))
    rows = []
    for i, j in edges:
        r = p[j] - p[i]
        d = np.linalg.norm(r)
        b = r / d
        P = (np.eye(3) - np.outer(b, b)) / d
        row = np.zeros((3, 3 * n))
        row[:, 3 * j:3 * j + 3] = P
        row[:, 3 * i:3 * i + 3] = -P
        rows.append(row)
    s = np.linalg.svd(np.vstack(rows), compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0]))


def test_rbr7_is_the_paper_graph_and_redundantly_rigid():
    g = G.rbr(7)
    expected = {(i, (i + 1) % 7) if i < (i + 1) % 7 else ((i + 1) % 7, i) for i in range(7)}
    expected |= {(0, 3), (1, 5), (2, 6), (0, 4)}
    assert set(map(tuple, g.edges.tolist())) == expected
    assert G.is_ibr(g) and rigidity_rank(g.edges, 7) == 3 * 7 - 4
    for k in range(g.m):
        sub = np.delete(g.edges, k, axis=0)
        assert rigidity_rank(sub, 7) == 3 * 7 - 4, f"not IBR without edge {g.edges[k]}"
    assert G.is_redundantly_rigid(g)


@pytest.mark.parametrize("n", [4, 5, 6, 8, 9])
def test_rbr_other_n(n):
    g = G.rbr(n)
    assert rigidity_rank(g.edges, n) == 3 * n - 4
    for k in range(g.m):
        assert rigidity_rank(np.delete(g.edges, k, axis=0), n) == 3 * n - 4


def test_line_cycle_not_ibr_complete_is():
    for n in (5, 7):
        assert not G.is_ibr(G.line(n)) and rigidity_rank(G.line(n).edges, n) < 3 * n - 4
        assert not G.is_ibr(G.cycle(n)) and rigidity_rank(G.cycle(n).edges, n) < 3 * n - 4
        assert G.is_ibr(G.complete(n))
    # a cycle is IBR but not redundantly: not the case in 3D for n = 7 (rank 3N-5), check the redundancy test
    assert not G.is_redundantly_rigid(G.cycle(7))
    assert not G.is_redundantly_rigid(G.complete(3))


def test_graph_layout_sorted():
    g = G.make_graph("custom", 4, "2-3, 1-0,0-2")
    assert g.edges.tolist() == [[0, 1], [0, 2], [2, 3]]
    assert g.neighbors == ([1, 2], [0], [0, 3], [2])
    assert G.make_graph("cycle", 5).edges.tolist() == [[0, 1], [0, 4], [1, 2], [2, 3], [3, 4]]


@pytest.mark.parametrize("text,word", [
    ("0-1,1-x", "malformed"), ("0-1,,1-2", "malformed"), ("", "empty"), ("0-1,1-1", "self loop"),
    ("0-1,1-0", "duplicate"), ("0-1,1-9", "outside"), ("0-1,2-3", "disconnected"), ("0--1", "malformed"),
])
def test_parse_errors_one_line(text, word):
    with pytest.raises(G.GraphError) as exc:
        G.make_graph("custom", 4, text)
    msg = str(exc.value)
    assert word in msg and "\n" not in msg


def test_make_graph_errors():
    with pytest.raises(G.GraphError, match="unknown graph"):
        G.make_graph("star", 4)
    with pytest.raises(G.GraphError, match="custom"):
        G.make_graph("custom", 4)
    with pytest.raises(G.GraphError, match="disconnected"):
        G.Graph("x", 4, [(0, 1), (2, 3)])
    with pytest.raises(G.GraphError):
        G.rbr(3)
