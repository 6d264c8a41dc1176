"""A plain per-drone transcription of one AS / CLF run (loops over drones and edges, the per-drone core
functions the distributed agent uses, exact sums) must reproduce the batched centralized simulator."""
import numpy as np
import pytest

from bearing_as_agent.core import active_sensing as AS, bearings as B, cbf, gramian as GR, observer, qp_clf
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.core.scenario import circle_formation, initial_conditions
from bearing_as_sim.engines.centralized import simulate


def reference_run(graph, P, seed, method, steps):
    n = graph.n
    p, p_hat = initial_conditions(seed, P)
    p_des = circle_formation(n, P.formation_radius)
    W = {tuple(e): P.g0 * np.eye(3) for e in graph.edges.tolist()}
    lam4 = []
    for step in range(steps + 1):
        G = np.zeros((3 * n, 3 * n))
        for (i, j), Wk in W.items():
            G[3 * i:3 * i + 3, 3 * j:3 * j + 3] -= Wk
            G[3 * j:3 * j + 3, 3 * i:3 * i + 3] -= Wk
            G[3 * i:3 * i + 3, 3 * i:3 * i + 3] += Wk
            G[3 * j:3 * j + 3, 3 * j:3 * j + 3] += Wk
        w, V = GR.spectrum(G)
        lam4.append(w[0])
        weights, size = GR.cluster_weights(w, P.tie_tol)
        Vb = V.reshape(n, 3, -1)[..., : int(size)]
        wts = weights[: int(size)]
        a = np.zeros((n, 3)); b = np.zeros(n); c = np.zeros((n, 3))
        for i in range(n):
            nb = graph.neighbors[i]
            beta_i, _ = B.neighbor_bearings(p[i], p[nb])
            d_hat = np.linalg.norm(p_hat[nb] - p_hat[i], axis=-1)
            e = p_hat - p_des
            a[i], b[i] = qp_clf.formation_terms_i(e[i], e[nb], P.gamma)
            if method == "as":
                g_i, s_i = AS.gradient_i(Vb[i][None] - Vb[nb], beta_i, d_hat, P.d_min, weights=wts)
                c[i] = AS.direction(g_i, s_i, P.grad_eps)
        u = np.zeros((n, 3))
        if method == "as":
            Hc, Ha, num, den = qp_clf.as_terms(a, b, c, P.k, P.eta)
            for i in range(n):
                u[i] = qp_clf.as_input_from_sums(Hc[i], Ha[i], num.sum(), den.sum(), P.k)
        else:
            for i in range(n):
                u[i] = qp_clf.clf_input_from_sums(a[i], b.sum(), np.sum(a * a))
        for i in range(n):   # CBF per drone with its proximity list
            others = [j for j in range(n) if j != i and np.linalg.norm(p[j] - p[i]) < P.r_prox]
            if others:
                u[i], _, _ = cbf.cbf_filter_i(u[i], p[others] - p[i], P.d_safe, P.gamma_c)
        if step == steps:
            break
        rate = np.zeros((n, 3))
        for i in range(n):
            nb = graph.neighbors[i]
            beta_i, _ = B.neighbor_bearings(p[i], p[nb])
            rate[i] = observer.observer_rate_i(p_hat[i], p_hat[nb], beta_i, u[i], P.k_e)
        for (i, j) in W:
            bij = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
            W[(i, j)] = W[(i, j)] + P.dt * (-P.rho * W[(i, j)] + np.eye(3) - np.outer(bij, bij))
        p_hat = p_hat + P.dt * rate
        p = p + P.dt * u
    return np.array(lam4), p, p_hat


@pytest.mark.parametrize("name,method", [("cycle", "as"), ("rbr", "as"), ("line", "clf")])
def test_per_drone_reference_equals_centralized(name, method):
    P = Params(duration=0.5)
    g = make_graph(name, 7)
    lam4, p, p_hat = reference_run(g, P, 5, method, P.steps)
    r = simulate(g, P, [5], method, record_every=10, exact=True)
    np.testing.assert_allclose(r["lambda4"][0], lam4[::10], rtol=1e-9)
    np.testing.assert_allclose(r["p_final"][0], p, atol=1e-9)
    np.testing.assert_allclose(r["p_hat_final"][0], p_hat, atol=1e-9)
