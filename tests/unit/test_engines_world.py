"""World (bearing_as_sim/world.py): measurements, integration and metrics against the core functions."""
import numpy as np

from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.core.scenario import initial_conditions
from bearing_as_sim.engines.noise import BearingNoise
from bearing_as_sim.engines.world import World


def test_measurements_integration_and_metrics():
    P = Params(r_prox=2.5)
    g = make_graph("rbr", P.n)
    w = World(g, P, 11)
    p0, ph0 = initial_conditions(11, P)
    np.testing.assert_array_equal(w.p, p0)
    np.testing.assert_array_equal(w.p_hat0, ph0)
    rng = np.random.default_rng(0)
    W = GR.initial_blocks(g.m, P.g0)
    p = p0.copy()
    for step in range(3):
        for i in range(g.n):
            m = w.measurements(i)
            assert m.step == step and m.neighbor_ids == tuple(g.neighbors[i])
            for j, b in zip(m.neighbor_ids, m.bearings):
                np.testing.assert_allclose(b, (p[j] - p[i]) / np.linalg.norm(p[j] - p[i]), atol=1e-15)
            near = [j for j in range(g.n) if j != i and np.linalg.norm(p[j] - p[i]) < P.r_prox]
            assert list(m.prox_ids) == near
            np.testing.assert_allclose(m.prox_rel, p[near] - p[i], atol=1e-15)
        u = rng.normal(size=(g.n, 3))
        beta, _ = B.bearings(p, g.edges)
        W = W + P.dt * (-P.rho * W + B.projectors(beta))
        p = p + P.dt * u
        w.step(u)
        np.testing.assert_allclose(w.p, p, atol=1e-15)
        np.testing.assert_allclose(w.measurements(0).applied_velocity, u[0])
    ev = GR.spectrum(GR.assemble(W, g.edges, g.n))[0]
    m = w.metrics(ph0)
    assert abs(m["lambda4"] - ev[0]) < 1e-12 and abs(m["lambda5"] - ev[1]) < 1e-12
    assert abs(m["estimation_error"] - MET.estimation_error(ph0, p)) < 1e-12
    assert abs(m["formation_error"] - MET.formation_error(p, w.p_des)) < 1e-12


def test_noisy_bearings_are_the_centralized_stream():
    P = Params(bearing_noise=0.02)
    g = make_graph("cycle", P.n)
    w = World(g, P, 5)
    ref = BearingNoise([5], g.n, g.edges, 0.02)
    for step in range(2):
        beta, _ = B.bearings(w.p, g.edges)
        noisy = ref.apply(beta[None], step)[0]
        for i in range(g.n):
            m = w.measurements(i)
            for j, b in zip(m.neighbor_ids, m.bearings):
                k = [tuple(e) for e in g.edges.tolist()].index((min(i, j), max(i, j)))
                np.testing.assert_allclose(b, noisy[k] * (1 if i < j else -1), atol=1e-15)
        w.step(np.ones((g.n, 3)) * 0.1)
