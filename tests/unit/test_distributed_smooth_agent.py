"""The Agent with the smooth AS law: its closed-loop Ritz pairs against the World's exact Gramian, the paper's
law untouched by the new fields, and the message layout of K vectors."""
import numpy as np
import pytest
from scipy.linalg import subspace_angles

from bearing_as_agent.core import graphs
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed import orthogonal_iteration as oi
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_sim.engines.distributed import simulate
from bearing_as_sim.engines.network import Network
from bearing_as_sim.engines.world import World


def _fly(graph, P, seed, steps):
    world = World(graph, P, seed)
    agents = [make_agent(graph, i, P, world.p_hat0[i], seed=seed, p_des=world.p_des) for i in range(graph.n)]
    net = Network(graph, 1, 0, 0.0, seed)
    net.handshake([a.initial_message() for a in agents])
    u = np.zeros((graph.n, 3))
    for k in range(steps):
        meas = [world.measurements(i) for i in range(graph.n)]
        boxes = net.inboxes(k)
        outs = [a.step(meas[i], boxes[i]) for i, a in enumerate(agents)]
        net.send([m for _, m in outs])
        for i, (ui, _) in enumerate(outs):
            u[i] = ui
        world.step(u)
    return world, agents


def test_smooth_agents_track_the_three_lowest_pairs():
    # rbr, 8 s (800 rounds, one per step, warm-started) along the smooth law's own trajectory; before about 7 s
    # the estimates are still in their transient, as the paper's power iteration is (its lambda4_hat spans -85..52 at
    # 5 s on this run)
    g = graphs.make_graph("rbr", 7)
    P = Params(duration=8.0, as_law="smooth")
    world, agents = _fly(g, P, 2, 800)
    w, V = world.spectrum()
    for a in agents:
        lam = np.array(a.lambdas_hat)
        assert len(lam) == 3 and np.all(np.abs(lam - w[:3]) < 2e-2 * w[:3]), (lam, w[:3])
    _, Z = oi.ritz(agents[0].cons.z, 3)
    Vh = np.concatenate([a.pi.eigvecs(agents[0].cons.z, Z, 7) for a in agents], axis=0)
    assert np.degrees(subspace_angles(Vh, V[:, :3]).max()) < 3.0
    # the first vector is v4 (the paper's power iteration runs in column 1)
    v = np.concatenate([a.v4_hat for a in agents])
    assert abs(v @ V[:, 0]) / np.linalg.norm(v) > 0.999


def test_the_smooth_fields_do_not_touch_the_papers_law():
    g = graphs.make_graph("cycle", 5)
    base = Params(n=5, duration=0.5)
    ref = simulate(g, base, [3], "as")
    other = simulate(g, base.replace(as_modes=2, as_power=3.0, as_rate_weight=1.0), [3], "as")
    for key in ("p_final", "p_hat_final", "lambda4_hat", "estimation_error"):
        assert np.array_equal(ref[key], other[key], equal_nan=True), key
    smooth = simulate(g, base.replace(as_law="smooth"), [3], "as")
    assert not np.array_equal(ref["p_final"], smooth["p_final"])


@pytest.mark.parametrize("K", [1, 2, 3])
def test_messages_carry_k_vectors(K):
    g = graphs.make_graph("rbr", 7)
    P = Params(as_law="smooth", as_modes=K, formation_task="yaw-free")
    a = make_agent(g, 0, P, np.zeros(3))
    m = a.initial_message()
    assert len(m.x) == 3 * K and a.layout.modes == K
    assert a.n_consensus == 3 * K + K * (K + 1) + 2 + 3
    clf = make_agent(g, 0, P, np.zeros(3), method="clf")     # CLF-only never reads the eigenvectors
    assert len(clf.initial_message().x) == 3 and clf.layout.modes == 1


@pytest.mark.parametrize("law", ["smooth", "paper"])
def test_the_smooth_law_extrapolates_the_yaw_fit_by_one_step(law):
    # the fit of step t holds the sums of step t-1; the smooth law turns it on by its last change (wrapped)
    g = graphs.make_graph("rbr", 7)
    a = make_agent(g, 0, Params(as_law=law, formation_task="yaw-free"), np.zeros(3))
    a._p_hat_nbrs = [[1.0, 0.0, 0.0]] * len(a.nbrs)
    fits = iter([0.1, 0.15, np.pi - 0.01, -np.pi + 0.01])

    class Fit:
        held_count = 0

        def step(self, A, B, S):
            return next(fits)
    a.yaw_fit = Fit()
    got = []
    for t in range(1, 5):
        a.t = t
        a._formation_terms()
        got.append(a.theta)
    if law == "paper":
        np.testing.assert_allclose(got, [0.1, 0.15, np.pi - 0.01, -np.pi + 0.01])
    else:
        np.testing.assert_allclose(got, [0.1, 0.2, 2 * np.pi - 0.17, -np.pi + 0.03], atol=1e-12)
