"""The sensing model in the distributed system (docs/ros.md, "Sensing constraints in the distributed system"): the Agent's gradient against the
batched core.sensing.gradient, the link pairing, the weighted fast forms, the World, and the bypass."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import gramian, observer
from bearing_as_agent.core import sensing as SE
from bearing_as_agent.core.bearings import bearings, projectors
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.messages import Measurements, NeighborMessage
from bearing_as_agent.distributed.sensing_links import (SensingLinks, blocks_step_weighted_i_fast,
                                                        observer_rate_weighted_i_fast)
from bearing_as_sim.engines.distributed import simulate
from bearing_as_sim.engines.world import World


def _formation(seed=0, n=7):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 3, size=(n, 3)) * [1.0, 1.0, 0.2]     # flat: most bearings near the cameras' plane
    psi = rng.uniform(-np.pi, np.pi, size=n)
    V = rng.normal(size=(n, 3))
    return p, psi, V


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_agent_gradient_equals_core_gradient_per_drone(seed):
    """With exact neighbour values (x_j = v4_j, true p_hat, true headings, the simulator's deliveries) each
    Agent's (c_i, h_i) is core.sensing.gradient of the whole formation, drone by drone; links seen only from
    the other end use the neighbour's shared bearing."""
    n = 7
    g = make_graph("rbr", n)
    P = Params(fov=120.0, sensing_range=3.0)
    cam = SE.Camera(P.fov, P.sensing_range)
    p, psi, V = _formation(seed, n)
    beta, d = bearings(p, g.edges)
    g_ref, h_ref, s_ref = SE.gradient(V, beta, d, psi, g.edges, cam, P.d_min)
    w_ij, w_ji = SE.directed_weights(beta, d, psi, g.edges, cam)
    assert 0 < np.sum((w_ij > 0) ^ (w_ji > 0)) and np.any(np.maximum(w_ij, w_ji) == 0)   # all three cases
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(g.edges)}

    def meas_of(i):
        ids, bs, ws = [], [], []
        for j in g.neighbors[i]:
            k = index[(min(i, j), max(i, j))]
            s = 1.0 if i < j else -1.0
            w = w_ij[k] if i < j else w_ji[k]
            if w > 0:
                ids.append(int(j)), bs.append(s * beta[k]), ws.append(w)
        return ids, np.array(bs).reshape(-1, 3), np.array(ws)

    shared = {}
    for i in range(n):
        ids, bs, ws = meas_of(i)
        shared[i] = (tuple(ids), tuple(ws), tuple(bs.reshape(-1)))
    steered = turned = 0
    for i in range(n):
        a = make_agent(g, i, P, p[i], psi0=psi[i])
        ids, bs, ws = meas_of(i)
        a.links.measure(0, ids, bs.tolist(), ws.tolist())
        a.psi = float(psi[i])
        a.p_hat = p[i].tolist()
        a._p_hat_nbrs = [tuple(p[j]) for j in a.nbrs]
        a.pi.x_used = V[i].tolist()
        nb = [NeighborMessage(j, 0, 1, tuple(p[j]), tuple(V[j]), (), heading=float(psi[j]), seen_ids=shared[j][0],
                              seen_weights=shared[j][1], seen_bearings=shared[j][2]) for j in a.nbrs]
        q = 1.0 / n                               # centred moment 1/N: v4_i - v4_j = x_i - x_j
        c, h = a._sensing_direction(nb, q)
        norm = np.linalg.norm(g_ref[i])
        if norm > P.grad_eps * s_ref[i] and norm > 0:
            np.testing.assert_allclose(c, g_ref[i] / norm, rtol=0, atol=1e-12)
            steered += 1
        else:                                     # sees nobody and is seen by nobody
            assert c == (0.0, 0.0, 0.0)
        assert abs(h - h_ref[i]) <= 1e-12 * max(1.0, abs(h_ref[i]))
        turned += h != 0.0
    assert steered >= 3 and turned >= 1   # the heading part is exercised (a neighbour inside the ramp)


def test_pairing_uses_the_same_step_at_both_ends():
    """Both ends of a link weigh it with the pair of the neighbour's message step; before that (handshake)
    the own weight counts for both halves; a link seen by neither end has no block."""
    i, j = SensingLinks(0, (1, 2)), SensingLinks(1, (0,))
    b01 = (1.0, 0.0, 0.0)
    i.measure(0, [1], [b01], [0.4])                     # 0 sees 1, not 2
    j.measure(0, [], [], [])                            # 1 sees nobody
    hs = NeighborMessage(1, 0, 0, (0, 0, 0), (0, 0, 0), ())
    W, b = i.blocks([hs, NeighborMessage(2, 0, 0, (0, 0, 0), (0, 0, 0), ())])
    assert W == [0.4, 0.0] and b[0] == b01 and i.fallbacks == 2
    m_i = NeighborMessage(0, 0, 1, (0, 0, 0), (0, 0, 0), (), 0.0, *i.shared())
    m_j = NeighborMessage(1, 0, 1, (0, 0, 0), (0, 0, 0), (), 0.0, *j.shared())
    i.measure(1, [], [], [])                            # step 1: 0 lost 1 as well
    j.measure(1, [0], [(-1.0, 0.0, 0.0)], [0.9])
    Wi, bi = i.blocks([m_j, NeighborMessage(2, 0, 1, (0, 0, 0), (0, 0, 0), ())])
    Wj, bj = j.blocks([m_i])
    assert Wi[0] == Wj[0] == 0.5 * (0.4 + 0.0)          # the pair of step 0 at both ends
    assert bi[0] == b01 and bj[0] == (-1.0, 0.0, 0.0)   # own step-0 bearing / own current one
    assert Wi[1] == 0.0


def test_weighted_fast_forms_against_core():
    rng = np.random.default_rng(3)
    K = 4
    b = rng.normal(size=(K, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    W = rng.uniform(0, 1, size=K)
    pi_, pj, u = rng.normal(size=3), rng.normal(size=(K, 3)), rng.normal(size=3)
    fast = observer_rate_weighted_i_fast(pi_.tolist(), pj.tolist(), b.tolist(), W.tolist(), u.tolist(), 0.1)
    ref = u - 0.1 * np.einsum("kxy,ky->x", W[:, None, None] * projectors(b), pi_ - pj)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
    ones = [1.0] * K
    assert observer_rate_weighted_i_fast(pi_.tolist(), pj.tolist(), b.tolist(), ones, u.tolist(), 0.1) == \
        observer.observer_rate_i_fast(pi_.tolist(), pj.tolist(), b.tolist(), u.tolist(), 0.1)
    G = [[1.0, 0.1, 0.2, 2.0, 0.3, 3.0] for _ in range(K)]
    fast = blocks_step_weighted_i_fast(G, b.tolist(), W.tolist(), 0.04, 0.01)
    full = np.array([[[r[0], r[1], r[2]], [r[1], r[3], r[4]], [r[2], r[4], r[5]]] for r in G])
    ref = full + 0.01 * gramian.blocks_rate(full, SE.weighted_blocks(b, W, W), 0.04)
    got = np.array([[[r[0], r[1], r[2]], [r[1], r[3], r[4]], [r[2], r[4], r[5]]] for r in fast])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    assert blocks_step_weighted_i_fast(G, b.tolist(), ones, 0.04, 0.01) == gramian.blocks_step_i_fast(
        G, b.tolist(), 0.04, 0.01)


def test_world_delivers_only_what_the_cameras_see():
    g = make_graph("rbr", 7)
    P = Params(fov=120.0, sensing_range=5.0, duration=1.0)
    w = World(g, P, 2)
    beta, d = bearings(w.p, g.edges)
    w_ij, w_ji = SE.directed_weights(beta, d, w.psi, g.edges, w.camera)
    total = 0
    for i in range(7):
        m = w.measurements(i)
        assert set(m.neighbor_ids) <= set(g.neighbors[i]) and list(m.neighbor_ids) == sorted(m.neighbor_ids)
        assert np.all(m.weights > 0) and len(m.weights) == len(m.bearings) == len(m.neighbor_ids)
        assert m.heading == w.psi[i]
        total += len(m.neighbor_ids)
    assert total == np.sum(w_ij > 0) + np.sum(w_ji > 0) < 2 * g.m
    met = w.metrics(w.p_hat0)
    assert met["sensing_edges"] == np.sum(np.maximum(w_ij, w_ji) > 0)
    W0 = w.W.copy()
    omega = np.linspace(-1, 1, 7)
    w.step(np.zeros((7, 3)), omega)
    np.testing.assert_allclose(w.W, W0 + P.dt * gramian.blocks_rate(W0, SE.weighted_blocks(beta, w_ij, w_ji),
                                                                       P.rho), rtol=0, atol=1e-15)
    np.testing.assert_allclose(w.psi, SE.heading_step(SE.initial_headings("centroid", w.p_hat0, g.edges),
                                                      omega, P.dt), rtol=0, atol=0)
    with pytest.raises(ValueError, match="heading rate"):
        w.step(np.zeros((7, 3)), np.full(7, math.nan))
    with pytest.raises(ParamError, match="cannot be turned off"):
        World(g, P, 2, sensing=False)


def test_forced_sensing_path_equals_the_bypass():
    """fov 360, sensing_range 0 with the sensing path forced on: the same run as the bypass. CLF (with bearing
    noise): bit for bit. AS: to 1e-12 over a short run (the gradient is summed in another order, ~1e-16, and
    AS amplifies rounding within seconds: docs/method.md, "Pitfalls")."""
    g = make_graph("rbr", 6)
    P = Params(n=6, duration=2.0, seed=1, bearing_noise=0.01)
    a = simulate(g, P, [1], "clf", record_every=10)
    b = simulate(g, P, [1], "clf", record_every=10, sensing=True)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert np.all(b["sensing_edges"] == g.m) and np.all(b["sensing_rigid"] == 1.0)
    P = Params(n=6, duration=0.5, seed=1)
    a = simulate(make_graph("cycle", 6), P, [1], "as", record_every=5)
    b = simulate(make_graph("cycle", 6), P, [1], "as", record_every=5, sensing=True)
    for k in a:
        np.testing.assert_allclose(np.asarray(b[k], float), np.asarray(a[k], float), rtol=0, atol=1e-12,
                                   err_msg=k)
    assert "sensing_edges" not in a and np.all(b["psi_final"] == World(make_graph("cycle", 6), P, 1).psi)


def test_constrained_run_turns_the_cameras_and_loses_links():
    """120 deg cameras with a 5 m range: the agents turn (AS: the heading gradient; CLF: the centroid law), the
    sensing framework loses edges, and a drone that sees nobody keeps going (no crash, finite estimates)."""
    g = make_graph("rbr", 7)
    P = Params(fov=120.0, sensing_range=5.0, duration=1.0, seed=0)
    for method in ("as", "clf"):
        r = simulate(g, P, [0], method, record_every=10)
        psi0 = World(g, P, 0).psi
        assert np.max(np.abs(r["psi_final"][0] - psi0)) > 1e-3, method
        assert np.all(r["sensing_edges"][0] < g.m) and np.all(np.isfinite(r["p_hat_final"]))
    blind = Params(n=3, fov=1.0, sensing_range=0.5, duration=0.2, min_init_dist=0.8, k_psi=0.0)
    r = simulate(make_graph("complete", 3), blind, [0], "as", record_every=5)
    assert np.all(r["sensing_edges"] == 0) and np.all(np.isfinite(r["p_hat_final"]))


def test_as_with_the_centroid_heading_law_turns_as_clf_does():
    """yaw_law "centroid": an AS agent aims its camera as CLF-only does (one step from the same start, with the
    cameras at heading 0, gives the same headings: omega_0 depends only on p_hat(0) and psi(0)); the default
    gradient law turns otherwise."""
    g = make_graph("rbr", 7)
    P = Params(fov=120.0, sensing_range=5.0, duration=0.01, seed=0, initial_heading="zero")
    clf = simulate(g, P, [0], "clf", record_every=1)["psi_final"]
    centroid = simulate(g, P.replace(yaw_law="centroid"), [0], "as", record_every=1)["psi_final"]
    gradient = simulate(g, P, [0], "as", record_every=1)["psi_final"]
    psi0 = World(g, P, 0).psi
    assert np.max(np.abs(clf - psi0)) > 1e-4
    np.testing.assert_allclose(centroid, clf, rtol=0, atol=1e-15)
    assert np.max(np.abs(gradient - clf)) > 1e-6
