"""The centralized engine's formation tasks and motion statistics, against independent computations:
the yaw-free and rotating inputs from the core's batched formulas (core.formation), and chatter /
over-u_max from the applied inputs recorded step by step."""
from __future__ import annotations

import numpy as np
import pytest

from bearing_as_agent.core import formation as FT
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_sim.engines.centralized import BatchSim, simulate


def batch(graph, params, method, seeds=(0, 1, 2)):
    return BatchSim([graph] * len(seeds), [method] * len(seeds), list(seeds), params, record_every=10,
                    compiled=False)


def nominal(sim):
    sim.measure()
    sim.rates()
    sim.spectrum()
    sim.nominal_input()
    return sim.u.copy()


@pytest.mark.parametrize("graph", ["cycle", "rbr"])
def test_yaw_free_clf_input_is_the_core_formula(graph):
    g = make_graph(graph, 7)
    P = Params(formation_task="yaw-free", duration=1.0)
    sim = batch(g, P, "clf")
    u = nominal(sim)
    _, a, theta, _, _ = FT.yaw_free_terms(sim.p_hat, sim.p_des, g.edges)
    a2, b = QP.formation_terms(sim.p_hat, FT.rotate_z(sim.p_des, theta), g.edges, P.gamma)
    np.testing.assert_allclose(a2, a, atol=1e-12)
    np.testing.assert_allclose(u, QP.clf_input(a, b), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(sim.yaw_fit.theta, theta, atol=1e-12)
    assert np.ptp(theta) > 0.1   # the seeds' estimates fit different rotations: the test sees per-run theta


def test_rotating_input_is_feedforward_plus_clf():
    g = make_graph("cycle", 7)
    P = Params(rotation_rate=0.3, duration=1.0)
    sim = batch(g, P, "clf")
    for _ in range(37):
        sim.step()
    t = sim.k * P.dt
    u = nominal(sim)
    a, b = QP.formation_terms(sim.p_hat, FT.desired_at(sim.p_des, 0.3, t), g.edges, P.gamma)
    np.testing.assert_allclose(u, FT.feedforward(sim.p_des, 0.3, t) + QP.clf_input(a, b), rtol=1e-10,
                               atol=1e-12)


def test_oriented_default_has_no_feedforward_and_fixed_target():
    g = make_graph("cycle", 7)
    P = Params(duration=1.0)
    sim = batch(g, P, "clf")
    u = nominal(sim)
    a, b = QP.formation_terms(sim.p_hat, sim.p_des, g.edges, P.gamma)
    np.testing.assert_allclose(u, QP.clf_input(a, b), rtol=1e-10, atol=1e-12)
    assert sim.u_ff is None and sim.yaw_fit is None


@pytest.mark.parametrize("method", ["as", "clf"])
def test_chatter_and_speed_excess_follow_their_definitions(method):
    """chatter = mean over the second half (steps k with 2k >= K, the final evaluation included) of
    max_i |u_i(t_k) - u_i(t_k - dt)|; over_u_max = steps whose filtered speed exceeds u_max."""
    g = make_graph("cycle", 7)
    # a crowded CBF: drone 1 starts 0.6 m from drone 0, inside d_safe (Params keeps d_safe below the sampled
    # starts' min_init_dist, so the test moves it), and the filtered speeds exceed u_max
    P = Params(duration=2.0, u_max=0.5, d_safe=1.0, min_init_dist=1.1, r_prox=3.0)
    sim = batch(g, P, method)
    sim.p[:, 1] = sim.p[:, 0] + np.array([0.6, 0.0, 0.0])
    us = []
    for _ in range(sim.steps):
        sim.step()
        us.append(sim.u.copy())
    res = sim.finish()
    us.append(sim.u.copy())
    us = np.array(us)                                   # (K + 1, R, N, 3): u(t_0) ... u(t_K)
    K = sim.steps
    jumps = np.linalg.norm(us[1:] - us[:-1], axis=-1).max(axis=-1)   # jumps[k-1] = |u(t_k) - u(t_{k-1})|
    ks = np.arange(1, K + 1)
    np.testing.assert_allclose(res["chatter"], jumps[2 * ks >= K].mean(axis=0), rtol=1e-12)
    speed = np.linalg.norm(us, axis=-1).max(axis=-1)
    np.testing.assert_allclose(res["over_u_max_fraction"], (speed > P.u_max * (1 + 1e-9)).mean(axis=0))
    np.testing.assert_allclose(res["over_u_max_peak"], np.maximum(speed.max(axis=0) - P.u_max, 0))
    assert np.all(res["over_u_max_fraction"] > 0)


def test_result_keys_and_yawfree_metric_is_rotation_invariant():
    g = make_graph("cycle", 7)
    res = simulate(g, Params(formation_task="yaw-free", duration=3.0), [0, 1], "as")
    for key in ("formation_error_yawfree", "formation_error_yawfree_final", "chatter", "yaw_fit_held_count"):
        assert key in res, key
    assert np.all(res["formation_error_yawfree_final"] <= res["formation_error_final"] + 1e-12)


def test_yaw_free_refuses_a_vertical_formation(monkeypatch):
    import bearing_as_sim.engines.centralized as C
    monkeypatch.setattr(C, "desired_formation", lambda P: np.c_[np.zeros(P.n), np.zeros(P.n), np.arange(P.n)])
    with pytest.raises(ParamError, match="vertical line"):
        batch(make_graph("cycle", 7), Params(formation_task="yaw-free", duration=1.0), "clf")
