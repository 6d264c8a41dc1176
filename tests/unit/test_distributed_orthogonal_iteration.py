"""Distributed orthogonal iteration (distributed/orthogonal_iteration.py) on fixed Gramians, checked against eigh;
K = 1 is power_iteration.py float for float."""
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
    g = graphs.make_graph(name, N)
    W = _moving_gramian(g, 2)
    x0 = np.random.default_rng(4).normal(size=(N, 3))
    s1, c1 = pi.run_fixed(W, g.edges, N, x0, 300, _h(g), D.pi_k1, D.pi_k3)
    s2, c2 = oi.run_fixed(W, g.edges, N, x0, 1, 300, _h(g), D.pi_k1, D.pi_k3)
    assert all(a.x == b.X[0] and a.x_used == b.X_used[0] for a, b in zip(s1, s2))
    assert all(a.z == b.z for a, b in zip(c1, c2))
    assert oi.n_channels(1) == pi.N_CHANNELS
    lam, Z = oi.ritz(c2[0].z, 1)
    assert lam[0] == pytest.approx(pi.rayleigh(c1[0].z), rel=1e-12)
    assert np.allclose(s2[0].eigvecs(c2[0].z, Z, N)[:, 0], pi.v4_estimate(s1[0].x_used, c1[0].z, N)) or \
        np.allclose(-s2[0].eigvecs(c2[0].z, Z, N)[:, 0], pi.v4_estimate(s1[0].x_used, c1[0].z, N))


@pytest.mark.parametrize("name,rounds", [("line", 4000), ("cycle", 1500), ("rbr", 1000), ("complete", 1500)])
def test_three_lowest_eigenpairs_match_eigh(name, rounds):
    # K = 3 with the spectra of the runs (h lambda6 up to 0.25 on complete: the deflation gain must follow it)
    g = graphs.make_graph(name, N)
    W = _moving_gramian(g, 1)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    X0 = np.random.default_rng(5).normal(size=(N, 9))
    states, cons = oi.run_fixed(W, g.edges, N, X0, 3, rounds, _h(g), D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, 3)
    assert np.all(rel < 1e-3), rel
    assert span < 0.5 and np.all(ang < 1.0), (ang, span)
    # the Ritz vectors are unit and C-orthonormal: the stacked blocks are orthonormal
    _, Z = oi.ritz(cons[0].z, 3)
    Vh = np.concatenate([s.eigvecs(cons[0].z, Z, N) for s in states], axis=0)
    assert np.allclose(Vh.T @ Vh, np.eye(3), atol=1e-3)


def test_too_few_rounds_is_detected():
    g = graphs.make_graph("line", N)
    W = _moving_gramian(g, 1)
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    states, cons = oi.run_fixed(W, g.edges, N, np.random.default_rng(5).normal(size=(N, 9)), 3, 300, _h(g),
                                D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, 3)
    assert span > 5.0


def test_tie_inside_the_block_costs_nothing():
    # lambda4 = lambda5 to 1e-4 (an avoided crossing along W(s) = (1 - s) W_A + s W_B, s by bisection on the
    # gap): K = 2 resolves the span and both eigenvalues; each vector alone is arbitrary inside it.
    g = graphs.make_graph("line", N)
    WA, WB = _moving_gramian(g, 11), _moving_gramian(g, 12)
    gap = lambda s: np.diff(gramian.spectrum(gramian.assemble((1 - s) * WA + s * WB, g.edges, N))[0][:2])[0]
    s = min(np.linspace(0, 1, 201), key=gap)
    from scipy.optimize import minimize_scalar
    s = minimize_scalar(gap, bounds=(max(0, s - 0.01), min(1, s + 0.01)), method="bounded",
                        options=dict(xatol=1e-10)).x
    W = (1 - s) * WA + s * WB
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, N))
    assert (w[1] - w[0]) < 1e-3 * w[0] and (w[2] - w[1]) > 0.2 * w[0]
    states, cons = oi.run_fixed(W, g.edges, N, np.random.default_rng(0).normal(size=(N, 6)), 2, 3000, _h(g),
                                D.pi_k1, D.pi_k3)
    rel, ang, span = _errors(states, cons, w, V, 2)
    assert np.all(rel < 1e-3) and span < 0.5, (rel, span)


def test_state_checks_its_size():
    with pytest.raises(ValueError):
        oi.OrthogonalIterationState([0.0] * 5, 2)
    assert oi.n_channels(3) == 9 + 12 and len(oi.pairs(3)) == 6
