"""Distributed orthogonal iteration (distributed/orthogonal_iteration.py) on fixed Gramians, checked against eigh;
K = 1 is power_iteration.py float for float where the adaptive gains do not bind."""
import numpy as np
import pytest
from scipy.linalg import subspace_angles

from bearing_as_agent.core import bearings, gramian, graphs
from bearing_as_agent.distributed import orthogonal_iteration as oi
from bearing_as_agent.distributed import power_iteration as pi
from bearing_as_agent.distributed.config import DistParams

D = DistParams()
N = 7


def _moving_gramian(graph, seed, spread=0.3, g0=0.5, scale=25.0, snaps=4):
    """W like (9) integrates it: g0 I3 plus the projectors of a few configurations near one another, so that
    lambda4 (the scale) is weakly observed and h lambda_k spans 0.003..0.3 as in the runs."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 4, (graph.n, 3))
    W = np.zeros((graph.m, 3, 3)) + g0 * np.eye(3)
    for _ in range(snaps):
        beta, _ = bearings.bearings(p + spread * rng.normal(size=p.shape), graph.edges)
        W += bearings.projectors(beta) * scale / snaps
    return W


def _h(graph, w_bar=25.5):
    return D.pi_step / (w_bar * pi.lap_bound([len(nb) for nb in graph.neighbors], graph.edges))


def _errors(states, cons, w, V, K):
    """(max over drones of the relative eigenvalue errors (K,), angle of each Ritz vector to its eigenvector
    (K,) [deg], largest principal angle of the span [deg]); Ritz vectors stacked with drone 0's normalisation."""
    rel = np.max([np.abs(oi.ritz(c.z, K)[0] - w[:K]) / w[:K] for c in cons], axis=0)
    _, Z = oi.ritz(cons[0].z, K)
    Vh = np.concatenate([s.eigvecs(cons[0].z, Z, N) for s in states], axis=0)
    ang = np.array([np.degrees(subspace_angles(Vh[:, k:k + 1], V[:, k:k + 1])[0]) for k in range(K)])
    return rel, ang, float(np.degrees(subspace_angles(Vh, V[:, :K]).max()))


@pytest.mark.parametrize("name", ["line", "rbr"])
def test_one_vector_is_power_iteration_bit_for_bit(name):
    # where neither adaptive gain binds (h rho_1 <= RATE_MAX, 2 h rho_1 <= k1; rho_1 <= lambda_max <= 1 / h
    # with the a-priori step, and the consensus transient's quotient stays below it here), K = 1 is the power
    # iteration float for float
    g = graphs.make_graph(name, N)
    W = _moving_gramian(g, 2)
    x0 = np.random.default_rng(4).normal(size=(N, 3))
    h, k1 = 0.01 * _h(g), 0.2
    s1, c1 = pi.run_fixed(W, g.edges, N, x0, 300, h, k1, D.pi_k3)
    s2, c2 = oi.run_fixed(W, g.edges, N, x0, 1, 300, h, k1, D.pi_k3)
    assert all(a.x == b.X[0] and a.x_used == b.X_used[0] for a, b in zip(s1, s2))
    assert all(a.z == b.z for a, b in zip(c1, c2))
    assert oi.n_channels(1) == pi.N_CHANNELS
    lam, Z = oi.ritz(c2[0].z, 1)
    assert lam[0] == pytest.approx(pi.rayleigh(c1[0].z), rel=1e-12)
    assert np.allclose(s2[0].eigvecs(c2[0].z, Z, N)[:, 0], pi.v4_estimate(s1[0].x_used, c1[0].z, N)) or \
        np.allclose(-s2[0].eigvecs(c2[0].z, Z, N)[:, 0], pi.v4_estimate(s1[0].x_used, c1[0].z, N))


@pytest.mark.parametrize("name,K,rounds", [("line", 3, 3000), ("cycle", 3, 1000), ("rbr", 3, 1000),
                                           ("complete", 2, 1000)])
def test_lowest_eigenpairs_match_eigh(name, K, rounds):
    # the spectra of the runs: h lambda spans 0.003 (line) .. 0.25 (complete's lambda6)
    g = graphs.make_graph(name, N)
    W = _moving_gramian(g, 1)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    X0 = np.random.default_rng(5).normal(size=(N, 3 * K))
    states, cons = oi.run_fixed(W, g.edges, N, X0, K, rounds, _h(g), D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, K)
    assert np.all(rel < 1e-3), rel
    assert span < 1.0 and np.all(ang < 1.0), (ang, span)
    # the Ritz vectors are unit and C-orthonormal: the stacked blocks are orthonormal
    _, Z = oi.ritz(cons[0].z, K)
    Vh = np.concatenate([s.eigvecs(cons[0].z, Z, N) for s in states], axis=0)
    assert np.allclose(Vh.T @ Vh, np.eye(K), atol=1e-3)


def test_column_one_does_not_depend_on_k():
    # complete graph, K = 3: lambda5..lambda7 are a near cluster at h lambda ~ 0.2-0.25 that the higher columns
    # do not resolve in 1000 rounds; column 1 is still the K = 1 iterate bit for bit and its pair is exact.
    g = graphs.make_graph("complete", N)
    W = _moving_gramian(g, 1)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    X0 = np.random.default_rng(5).normal(size=(N, 9))
    s3, c3 = oi.run_fixed(W, g.edges, N, X0, 3, 1000, _h(g), D.pi_k1, D.pi_k3)
    s1, c1 = oi.run_fixed(W, g.edges, N, X0[:, :3], 1, 1000, _h(g), D.pi_k1, D.pi_k3)
    assert all(a.X[0] == b.X[0] for a, b in zip(s1, s3))
    assert abs(oi.ritz(c1[0].z, 1)[0][0] - w[0]) < 1e-6 * w[0]
    theta, _ = oi.ritz(c3[0].z, 3)
    assert abs(theta[0] - w[0]) < 1e-3 * w[0]


def test_column_one_keeps_v4_where_h_lambda4_passes_k1():
    # A well-conditioned Gramian (wide spread of configurations, as (9) integrates late in a run): with the
    # a-priori step h lambda4 = 0.12 > k1 = 0.1, so the power iteration's translation mode outgrows v4 and its
    # pair is wrong; the adaptive step and deflation keep column 1 on v4 (against eigh).
    g = graphs.make_graph("rbr", N)
    W = _moving_gramian(g, 1, spread=1.0, snaps=30)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    h = _h(g)
    assert h * w[0] > D.pi_k1 and h * w[-1] < 1.0
    x0 = np.random.default_rng(4).normal(size=(N, 3))
    s1, c1 = pi.run_fixed(W, g.edges, N, x0, 1000, h, D.pi_k1, D.pi_k3)
    assert not abs(pi.rayleigh(c1[0].z) - w[0]) < 0.1 * w[0]
    s2, c2 = oi.run_fixed(W, g.edges, N, x0, 1, 1000, h, D.pi_k1, D.pi_k3)
    theta, Z = oi.ritz(c2[0].z, 1)
    assert abs(theta[0] - w[0]) < 1e-6 * w[0]
    v = np.concatenate([s.eigvecs(c2[0].z, Z, N) for s in s2], axis=0)[:, 0]
    assert abs(v @ V[:, 0]) > 1 - 1e-6


def test_too_few_rounds_is_detected():
    g = graphs.make_graph("line", N)
    W = _moving_gramian(g, 1)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    states, cons = oi.run_fixed(W, g.edges, N, np.random.default_rng(5).normal(size=(N, 9)), 3, 300, _h(g),
                                D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, 3)
    assert span > 5.0 and np.max(rel) > 1e-2


def test_tie_inside_the_block_costs_nothing():
    # Near G(0) = L (x) g0 I3 every Laplacian eigenvalue is a triple: on the line lambda4..lambda6 agree to 3e-4
    # (a weak projector term splits them), lambda7 is 3.8 times larger. K = 3 holds the whole tied eigenspace:
    # its span and the three eigenvalues converge; each vector alone is arbitrary inside it.
    g = graphs.make_graph("line", N)
    W = _moving_gramian(g, 3, g0=0.5, scale=1e-3)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    assert (w[2] - w[0]) < 1e-3 * w[0] and w[3] > 3 * w[2]
    states, cons = oi.run_fixed(W, g.edges, N, np.random.default_rng(0).normal(size=(N, 9)), 3, 1000,
                                _h(g, 0.501), D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, 3)
    assert np.all(rel < 1e-4) and span < 0.1, (rel, span)


def test_state_checks_its_size():
    with pytest.raises(ValueError):
        oi.OrthogonalIterationState([0.0] * 5, 2)
    assert oi.n_channels(3) == 9 + 12 and len(oi.pairs(3)) == 6
