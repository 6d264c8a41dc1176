"""Bearings, bearing Laplacian, observer (8) and Gramian (9). Independent checks: explicit Python loops
over edges with Kronecker products, numpy.linalg.eigh of the full matrix."""
import numpy as np
import pytest

from bearing_as_agent.core import bearings as B, gramian as Gr, graphs, observer
from bearing_as_agent.core.graphs import make_graph


def loop_laplacian(p, edges, n):
    L = np.zeros((3 * n, 3 * n))
    for i, j in edges:
        b = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
        P = np.eye(3) - np.outer(b, b)
        e = np.zeros(n)
        e[i], e[j] = -1, 1
        L += np.kron(np.outer(e, e), P)
    return L


def test_bearing_laplacian_batched_matches_loop():
    rng = np.random.default_rng(0)
    g = graphs.rbr(7)
    p = rng.standard_normal((4, 2, 7, 3))
    L = B.bearing_laplacian(p, g.edges)
    assert L.shape == (4, 2, 21, 21)
    for a in range(4):
        for c in range(2):
            np.testing.assert_allclose(L[a, c], loop_laplacian(p[a, c], g.edges, 7), atol=1e-12)
    beta, d = B.bearings(p, g.edges)
    np.testing.assert_allclose(np.linalg.norm(beta, axis=-1), 1.0)
    assert np.allclose(L @ p.reshape(4, 2, 21, 1), 0.0)   # L_beta p = 0


def test_gramian_stays_matrix_weighted_laplacian():
    rng = np.random.default_rng(1)
    g = graphs.cycle(6)
    n, dt, rho = 6, 0.01, 0.04
    W = Gr.initial_blocks(g.m, 0.5, (3,))
    p = rng.uniform(0, 4, (3, n, 3))
    vel = rng.standard_normal((3, n, 3))
    for s in range(400):
        beta, _ = B.bearings(p, g.edges)
        W = W + dt * Gr.blocks_rate(W, B.projectors(beta), rho)
        p = p + dt * (vel + np.sin(0.05 * s) * rng.standard_normal((3, n, 3)))
    G = Gr.assemble(W, g.edges, n)
    U = np.kron(np.ones((n, 1)), np.eye(3))
    adj = np.zeros((n, n), bool)
    adj[g.edges[:, 0], g.edges[:, 1]] = adj[g.edges[:, 1], g.edges[:, 0]] = True
    for r in range(3):
        assert np.allclose(G[r], G[r].T, atol=1e-13)
        assert np.linalg.eigvalsh(G[r]).min() > -1e-12
        assert np.allclose(G[r] @ U, 0.0, atol=1e-12)
        for i in range(n):
            for j in range(n):
                blk = G[r, 3 * i:3 * i + 3, 3 * j:3 * j + 3]
                if i != j and not adj[i, j]:
                    assert np.all(blk == 0.0)
                if i != j and adj[i, j]:
                    assert np.linalg.eigvalsh(blk).max() <= 1e-12      # off-diagonal blocks NSD (10)
    # spectrum on the complement = full spectrum minus the three translation zeros
    w, V = Gr.spectrum(G)
    full = np.linalg.eigvalsh(G)
    np.testing.assert_allclose(w, full[:, 3:], atol=1e-10)
    assert np.allclose(np.swapaxes(V, -1, -2) @ U, 0.0, atol=1e-12)
    lam4 = w[:, 0]
    v4 = V[:, :, 0]
    np.testing.assert_allclose(np.einsum("ri,rij,rj->r", v4, G, v4), lam4, atol=1e-12)


def test_tie_mask():
    w = np.array([[1.0, 1.0005, 1.2, 2.0], [1.0, 1.01, 1.02, 3.0]])
    m = Gr.tie_mask(w, 1e-3)
    assert m.tolist() == [[True, True, False, False], [True, False, False, False]]
    wts, size = Gr.cluster_weights(w, 1e-3)
    assert size.tolist() == [2, 1] and np.allclose(wts.sum(-1), 1.0)


def test_observer_converges_on_rigid_graph_and_error_mean_invariant():
    rng = np.random.default_rng(2)
    g = graphs.rbr(7)
    n, dt, k_e = 7, 0.01, 0.5
    p = rng.uniform(0, 4, (n, 3))
    p_hat = p + rng.normal(0, 0.8, (n, 3))
    # drones move independently (bearings vary: the scale mode, unobservable from constant bearings, decays)
    om, ph = rng.uniform(0.2, 0.6, (n, 3)), rng.uniform(0, 6, (n, 3))
    mean0 = (p_hat - p).mean(axis=0)
    err0 = np.linalg.norm((p_hat - p) - mean0, axis=1).mean()
    for s in range(8000):
        u = 0.5 * np.cos(om * s * dt + ph)
        beta, _ = B.bearings(p, g.edges)
        rate = observer.observer_rate(p_hat, u, beta, g.edges, k_e)
        # independent check of the rate: u - k_e L_beta p_hat with a loop-built L_beta
        if s % 1500 == 0:
            ref = u.reshape(-1) - k_e * loop_laplacian(p, g.edges, n) @ p_hat.reshape(-1)
            np.testing.assert_allclose(rate.reshape(-1), ref, atol=1e-12)
        p_hat = p_hat + dt * rate
        p = p + dt * u
    e = p_hat - p
    np.testing.assert_allclose(e.mean(axis=0), mean0, atol=1e-12)
    err = np.linalg.norm(e - e.mean(axis=0), axis=1).mean()
    assert err < 0.04 * err0   # 1.21 -> 0.03 m in 80 s


def test_observer_per_drone_form_matches():
    rng = np.random.default_rng(3)
    g = graphs.rbr(7)
    p, p_hat, u = (rng.standard_normal((7, 3)) for _ in range(3))
    beta, _ = B.bearings(p, g.edges)
    full = observer.observer_rate(p_hat, u, beta, g.edges, 0.1)
    for i in range(7):
        nb = g.neighbors[i]
        bij, _ = B.neighbor_bearings(p[i], p[nb])
        ri = observer.observer_rate_i(p_hat[i], p_hat[nb], bij, u[i], 0.1)
        np.testing.assert_allclose(ri, full[i], atol=1e-12)



@pytest.mark.parametrize("seed", range(10))
def test_observer_rate_i_fast_matches_plain_form(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    ph_i, ph_n, u = rng.normal(size=3), rng.normal(size=(K, 3)), rng.normal(size=3)
    beta, _ = B.neighbor_bearings(np.zeros(3), rng.normal(size=(K, 3)))   # unit vectors
    ref = observer.observer_rate_i(ph_i, ph_n, beta, u, 0.1)
    got = observer.observer_rate_i_fast(ph_i.tolist(), ph_n.tolist(), beta.tolist(), u.tolist(), 0.1)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_blocks_step_i_fast_matches_plain_form(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    A = rng.normal(size=(K, 3, 3))
    W = A @ np.swapaxes(A, -1, -2)
    beta, _ = B.neighbor_bearings(np.zeros(3), rng.normal(size=(K, 3)))   # unit vectors
    rho, dt = rng.uniform(0.01, 1.0), rng.uniform(1e-3, 0.05)
    ref = W + dt * Gr.blocks_rate(W, B.projectors(beta), rho)
    sym6 = [0, 1, 2, 4, 5, 8]                      # (xx, xy, xz, yy, yz, zz) of a flattened 3x3
    got = Gr.blocks_step_i_fast(W.reshape(K, 9)[:, sym6].tolist(), beta.tolist(), rho, dt)
    np.testing.assert_allclose(got, ref.reshape(K, 9)[:, sym6], rtol=1e-12, atol=1e-14)

def test_assembly_of_nonsymmetric_blocks_matches_loop():
    # the scatter must put W_k at (i, j) and W_k^T at (j, i), whatever W_k is
    rng = np.random.default_rng(4)
    g = graphs.rbr(7)
    W = rng.standard_normal((2, g.m, 3, 3))
    L = B.laplacian_from_blocks(W, g.edges, 7)
    for r in range(2):
        ref = np.zeros((21, 21))
        for k, (i, j) in enumerate(g.edges):
            ref[3 * i:3 * i + 3, 3 * j:3 * j + 3] -= W[r, k]
            ref[3 * j:3 * j + 3, 3 * i:3 * i + 3] -= W[r, k].T
            ref[3 * i:3 * i + 3, 3 * i:3 * i + 3] += W[r, k]
            ref[3 * j:3 * j + 3, 3 * j:3 * j + 3] += W[r, k]
        np.testing.assert_allclose(L[r], ref, atol=1e-14)


def test_deflated_assembly_equals_projected_laplacian():
    """assemble_deflated(W) == Q^T assemble(W) Q (Q: the translation complement), batched and with masked
    (zero) edge blocks; its eigenvalues are spectrum(G)'s."""
    rng = np.random.default_rng(4)
    for name in ("line", "rbr", "complete"):
        g = make_graph(name, 7)
        A = rng.standard_normal((3, len(g.edges), 3, 3))
        W = A @ np.swapaxes(A, -1, -2)                        # symmetric PSD blocks, as (9) keeps them
        W[1, 0] = 0.0                                         # an absent (masked) edge
        G = Gr.assemble(W, g.edges, 7)
        Q = Gr.translation_complement(7)
        Gd = Gr.assemble_deflated(W, g.edges, 7)
        np.testing.assert_allclose(Gd, Q.T @ G @ Q, atol=1e-12 * np.abs(G).max())
        np.testing.assert_allclose(np.linalg.eigvalsh(Gd), Gr.spectrum(G)[0], atol=1e-10)
        w, V = Gr.spectrum_deflated(Gd, 7)
        np.testing.assert_allclose(np.einsum("rik,rij,rjk->rk", V, G, V), w, atol=1e-10)
