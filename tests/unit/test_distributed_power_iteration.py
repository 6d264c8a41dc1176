"""Distributed power iteration (distributed/power_iteration.py) on fixed Gramians, checked against eigh."""
import numpy as np
import pytest
from scipy.linalg import subspace_angles

from bearing_as_agent.core import bearings, gramian, graphs
from bearing_as_agent.core.params import ParamError
from bearing_as_agent.distributed import power_iteration as pi
from bearing_as_agent.distributed.config import DistParams

D = DistParams()


def _gramian_from_configs(graph, positions, scale=25.0, g0=0.0):
    """A Gramian-like W: average of projectors over a few configurations (what (9) integrates)."""
    W = np.zeros((graph.m, 3, 3)) + g0 * np.eye(3)
    for p in positions:
        beta, _ = bearings.bearings(p, graph.edges)
        W += bearings.projectors(beta) * scale / len(positions)
    return W


def _h(graph, w_bar=25.0):
    deg = [len(nb) for nb in graph.neighbors]
    return D.pi_step / (w_bar * pi.lap_bound(deg, graph.edges))


def _outside(x, V):
    """Norm of the part of the centred, unit-normalised x outside span(V) (V orthonormal columns)."""
    xc = (x - x.mean(axis=0)).reshape(-1)
    xc = xc / np.linalg.norm(xc)
    return np.linalg.norm(xc - V @ (V.T @ xc))


def test_lambda_bound_holds():
    rng = np.random.default_rng(3)
    for name in ("line", "cycle", "rbr", "complete"):
        g = graphs.make_graph(name, 7)
        W = _gramian_from_configs(g, rng.uniform(0, 4, (2, 7, 3)), g0=0.5)
        lmax = np.linalg.eigvalsh(gramian.assemble(W, g.edges, 7))[-1]
        assert lmax <= 25.5 * pi.lap_bound([len(nb) for nb in g.neighbors], g.edges) + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_converges_with_clear_gap(seed, sign):
    g = graphs.make_graph("line", 7)
    W = _gramian_from_configs(g, np.random.default_rng(1).uniform(0, 4, (3, 7, 3)))
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, 7))
    h = _h(g)
    assert (w[1] - w[0]) / w[0] > 0.3                      # the clear gap this test is about
    rounds = int(20.0 / (h * (w[1] - w[0])))                 # e^-20 of the initial misalignment
    x0 = sign * np.random.default_rng(100 + seed).normal(size=(7, 3))
    states, cons = pi.run_fixed(W, g.edges, 7, x0, rounds, h, D.pi_k1, D.pi_k3)
    lam_hat = np.array([pi.rayleigh(c.z) for c in cons])
    assert np.all(np.abs(lam_hat - w[0]) <= 0.02 * w[0])
    x = np.array([s.x_used for s in states])
    assert _outside(x, V[:, :1]) < 0.05
    # the per-drone v4 estimate matches v4 up to sign
    v = np.array([pi.v4_estimate(s.x_used, c.z, 7) for s, c in zip(states, cons)]).reshape(-1)
    assert min(np.linalg.norm(v - V[:, 0]), np.linalg.norm(v + V[:, 0])) < 0.05


def test_not_converged_early_is_detected():
    # The same check fails after too few rounds: the test above can fail.
    g = graphs.make_graph("line", 7)
    W = _gramian_from_configs(g, np.random.default_rng(1).uniform(0, 4, (3, 7, 3)))
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, 7))
    states, _ = pi.run_fixed(W, g.edges, 7, np.random.default_rng(7).normal(size=(7, 3)), 20, _h(g),
                          D.pi_k1, D.pi_k3)
    assert _outside(np.array([s.x_used for s in states]), V[:, :1]) > 0.05


def test_tie_converges_into_tied_eigenspace():
    # A near tie that is not of G(0)'s Kronecker form: along W(s) = (1-s) W_A + s W_B (two random Gramians
    # on the line graph) lambda4 and lambda5 have an avoided crossing; s was found by minimising the gap.
    g = graphs.make_graph("line", 7)
    rng = np.random.default_rng(27)
    WA = _gramian_from_configs(g, rng.uniform(0, 4, (2, 7, 3)))
    WB = _gramian_from_configs(g, rng.uniform(0, 4, (2, 7, 3)))
    s = 0.3522847671137967
    W = (1 - s) * WA + s * WB
    w, V = gramian.spectrum(gramian.assemble(W, g.edges, 7))
    assert (w[1] - w[0]) < 1e-3 * w[0] and (w[2] - w[1]) > 0.3 * w[0]
    h = _h(g)
    rounds = int(12.0 / (h * (w[2] - w[0])))
    for seed in (0, 1, 2):
        x0 = np.random.default_rng(seed).normal(size=(7, 3))
        states, cons = pi.run_fixed(W, g.edges, 7, x0, rounds, h, D.pi_k1, D.pi_k3)
        x = np.array([s.x_used for s in states])
        xc = (x - x.mean(axis=0)).reshape(-1, 1)
        assert subspace_angles(xc, V[:, :2])[0] < 0.02            # inside the tied eigenspace
        lam_hat = pi.rayleigh(cons[0].z)
        assert abs(lam_hat - w[0]) <= 0.02 * w[0]


@pytest.mark.parametrize("bad", [dict(pi_k3=0.7), dict(pi_step=1.5), dict(pi_k1=0.0), dict(cons_eps=1.2),
                                 dict(cons_leak=-0.1), dict(rounds=0), dict(pi_k1=float("nan"))])
def test_bad_gains_refused(bad):
    with pytest.raises(ParamError) as err:
        DistParams(**bad)
    msg = str(err.value)
    assert "\n" not in msg and list(bad)[0] in msg
