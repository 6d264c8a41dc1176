"""Active-sensing gradient (13)-(19): central finite differences of the position-dependent part of lambda4'
(G and v4 held fixed), basis independence of the tie average on a tie that is not of the Kronecker form
of G(0), and the direction c_i."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import active_sensing as AS, bearings as B, gramian as Gr, graphs


def fd_gradient(p, v, edges, h=1e-6):
    g = np.zeros_like(p)
    for i in range(p.shape[0]):
        for x in range(3):
            dp = np.zeros_like(p)
            dp[i, x] = h
            g[i, x] = (AS.lambda4_rate_position_part(p + dp, v, edges)
                       - AS.lambda4_rate_position_part(p - dp, v, edges)) / (2 * h)
    return g


@pytest.mark.parametrize("name", ["line", "cycle", "rbr", "complete"])
def test_gradient_matches_finite_differences(name):
    rng = np.random.default_rng(10)
    g = graphs.make_graph(name, 7)
    for _ in range(3):
        p = rng.uniform(0, 4, (7, 3))
        v = rng.standard_normal((7, 3))
        v /= np.linalg.norm(v)
        beta, d = B.bearings(p, g.edges)
        grad, scale = AS.gradient(v, beta, d, g.edges, d_min=1e-6)
        ref = fd_gradient(p, v, g.edges)
        np.testing.assert_allclose(grad, ref, atol=1e-7 * np.abs(ref).max())
        assert np.all(np.linalg.norm(grad, axis=-1) <= scale + 1e-12)
        # per-drone form gives the same
        for i in range(7):
            nb = g.neighbors[i]
            bij, dij = B.neighbor_bearings(p[i], p[nb])
            gi, si = AS.gradient_i(v[i] - v[nb], bij, dij, 1e-6)
            np.testing.assert_allclose(gi, grad[i], atol=1e-12)
            np.testing.assert_allclose(si, scale[i], atol=1e-12)


def test_edge_term_orthogonal_to_own_bearing():
    # Prop. III.1: each edge's contribution is orthogonal to that edge's bearing
    rng = np.random.default_rng(11)
    p = rng.standard_normal((2, 3))
    v = rng.standard_normal((2, 3))
    beta, d = B.bearings(p, np.array([[0, 1]]))
    grad, _ = AS.gradient(v, beta, d, np.array([[0, 1]]), 1e-6)
    assert abs(grad[0] @ beta[0]) < 1e-12


def test_distance_floor():
    p = np.array([[0.0, 0, 0], [0.05, 0, 0]])
    v = np.array([[0.0, 1, 0], [0.3, 0, 0.2]])
    e = np.array([[0, 1]])
    beta, d = B.bearings(p, e)
    g1, _ = AS.gradient(v, beta, d, e, d_min=0.1)
    g2, _ = AS.gradient(v, beta, np.array([0.1]), e, d_min=0.1)
    np.testing.assert_allclose(g1, g2)


def tied_gramian(rng, n=6, mult=2):
    """A matrix-weighted Laplacian with a `mult`-fold tied lambda4 that is not of Kronecker form: random
    PSD edge weights, then its lowest `mult` complement eigenvalues are set equal (same eigenvectors)."""
    g = graphs.complete(n)
    A = rng.standard_normal((g.m, 3, 3))
    W = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(3)
    G = Gr.assemble(W, g.edges, n)
    w, V = Gr.spectrum(G)
    w2 = w.copy()
    w2[:mult] = w[0]
    Gt = V @ np.diag(w2) @ V.T
    return (Gt + Gt.T) / 2


def test_tie_average_is_basis_independent():
    rng = np.random.default_rng(12)
    n = 6
    Gt = tied_gramian(rng, n, 2)
    w, V = Gr.spectrum(Gt)
    assert w[1] - w[0] < 1e-12 * w[0] and w[2] - w[0] > 1e-2 * w[0]     # a genuine 2-fold tie
    weights, size = Gr.cluster_weights(w, 1e-3)
    assert size == 2
    p = rng.uniform(0, 4, (n, 3))
    edges = graphs.complete(n).edges
    beta, d = B.bearings(p, edges)
    Vn = V.reshape(n, 3, -1)
    g_avg, _ = AS.gradient(Vn, beta, d, edges, 1e-6, weights=weights)
    # rotate inside the tied eigenspace: the average must not change, single-vector gradients do
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    V2 = V.copy()
    V2[:, :2] = V[:, :2] @ R
    np.testing.assert_allclose(Gt @ V2[:, :2], w[0] * V2[:, :2], atol=1e-10)   # still eigenvectors
    g_avg2, _ = AS.gradient(V2.reshape(n, 3, -1), beta, d, edges, 1e-6, weights=weights)
    np.testing.assert_allclose(g_avg2, g_avg, atol=1e-12)
    g_a, _ = AS.gradient(V[:, 0].reshape(n, 3), beta, d, edges, 1e-6)
    g_b, _ = AS.gradient(V2[:, 0].reshape(n, 3), beta, d, edges, 1e-6)
    assert np.abs(g_a - g_b).max() > 1e-3 * np.abs(g_a).max()
    # independent: mean of finite-difference gradients over the two basis vectors
    ref = 0.5 * (fd_gradient(p, V2[:, 0].reshape(n, 3), edges) + fd_gradient(p, V2[:, 1].reshape(n, 3), edges))
    np.testing.assert_allclose(g_avg, ref, atol=1e-7 * np.abs(ref).max())


def test_kronecker_tie_of_G0_averages_to_zero():
    g = graphs.rbr(7)
    G0 = Gr.assemble(Gr.initial_blocks(g.m, 0.5), g.edges, 7)
    w, V = Gr.spectrum(G0)
    weights, size = Gr.cluster_weights(w, 1e-3)
    assert size % 3 == 0
    p = np.random.default_rng(13).uniform(0, 4, (7, 3))
    beta, d = B.bearings(p, g.edges)
    grad, scale = AS.gradient(V.reshape(7, 3, -1), beta, d, g.edges, 0.1, weights=weights)
    assert np.abs(grad).max() < 1e-12 * scale.max()
    assert np.all(AS.direction(grad, scale, 1e-9) == 0.0)


def test_direction():
    g = np.array([[3.0, 4.0, 0.0], [1e-15, 0, 0], [0, 0, 0]])
    c = AS.direction(g, np.array([1.0, 1.0, 0.0]), 1e-9)
    np.testing.assert_allclose(c, [[0.6, 0.8, 0], [0, 0, 0], [0, 0, 0]])


def test_gradient_cluster_fast_form_equals_plain_form():
    rng = np.random.default_rng(14)
    g = graphs.rbr(7)
    V = rng.standard_normal((3, 7, 3, 4))
    wts = np.array([[0.5, 0.5, 0, 0], [1, 0, 0, 0], [1 / 3, 1 / 3, 1 / 3, 0]])
    p = rng.standard_normal((3, 7, 3))
    beta, d = B.bearings(p, g.edges)
    ew = (rng.uniform(size=(3, g.m)) > 0.3).astype(float)
    S = AS.edge_moments(V, wts, g.edges)
    ref = AS.gradient_from_moments(S, beta, d, g.edges, 7, 0.1, ew)
    fast = AS.gradient_cluster(V, wts, beta, d, g.edges, 7, 0.1, ew)
    np.testing.assert_allclose(fast[0], ref[0], atol=1e-12)
    np.testing.assert_allclose(fast[1], ref[1], atol=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_direction_i_fast_matches_plain_form(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    x_i, x_n = rng.normal(size=3), rng.normal(size=(K, 3))
    s = rng.uniform(0.1, 2.0)
    beta, _ = B.neighbor_bearings(np.zeros(3), rng.normal(size=(K, 3)))   # unit vectors
    ph_i = rng.normal(size=3)
    ph_n = ph_i + rng.normal(size=(K, 3)) * (0.05 if seed % 4 == 0 else 1.0)   # some below d_min
    v_diff = (x_i[None] - x_n) * s
    d_hat = np.linalg.norm(ph_n - ph_i, axis=-1)
    g, scale = AS.gradient_i(v_diff, beta, d_hat, 0.1)
    for eps in (1e-9, 0.5 * np.linalg.norm(g) / scale, 2.0 * np.linalg.norm(g) / scale):
        c_ref = AS.direction(g, scale, eps)
        c, g2, sc2 = AS.direction_i_fast(x_i.tolist(), x_n.tolist(), s, beta.tolist(), ph_i.tolist(),
                                         ph_n.tolist(), 0.1, eps)
        np.testing.assert_allclose(g2, g, rtol=1e-12, atol=1e-14)
        assert math.isclose(sc2, scale, rel_tol=1e-12)
        np.testing.assert_allclose(c, c_ref, atol=1e-12)
