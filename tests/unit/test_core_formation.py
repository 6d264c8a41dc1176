"""Formation tasks (core.formation): yaw-free fit against a generic minimizer over theta, its gradient by
central differences, the per-drone and consensus forms, the held fit, the rotating reference and its
feed-forward, the yaw-free metric, and the parameter checks."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from bearing_as_agent.core import formation as F
from bearing_as_agent.core import graphs, metrics, qp_clf
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import circle_formation


# ------------------------------------------------------------------------------ independent references
def Rz(theta):
    """R_z(theta) = [[c, -s, 0], [s, c, 0], [0, 0, 1]] written out (not the module's rotate_z)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cost_at(p_hat, p_des, edges, theta, w=None):
    """1/2 sum_E w |p_hat_ij - R_z(theta) p^d_ij|^2 by a loop over edges."""
    R = Rz(theta)
    total = 0.0
    for k, (i, j) in enumerate(edges):
        r = (p_hat[i] - p_hat[j]) - R @ (p_des[i] - p_des[j])
        total += 0.5 * (1.0 if w is None else w[k]) * r @ r
    return total


def generic_min(fun):
    """Global minimum over theta of a 2*pi-periodic function: a grid, then bounded Brent around the best."""
    grid = np.linspace(-np.pi, np.pi, 721)
    vals = [fun(t) for t in grid]
    t0 = grid[int(np.argmin(vals))]
    r = minimize_scalar(fun, bounds=(t0 - 0.02, t0 + 0.02), method="bounded",
                        options={"xatol": 1e-12, "maxiter": 500})
    return r.x, r.fun


def angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def random_case(rng, n=7, graph="rbr"):
    g = graphs.make_graph(graph, n)
    p_des = circle_formation(n, 2.0) + rng.normal(0, 0.3, (n, 3))
    p_hat = rng.uniform(0, 4, (n, 3))
    return g.edges, p_hat, p_des


def central_grad(fun, x, h=1e-6):
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        g[idx] = (fun(xp) - fun(xm)) / (2 * h)
    return g


def degenerate_estimate(rng, p_des, edges, scale=1.0):
    """Estimates whose xy part is projected onto the null space of the linear map p_hat_xy -> (A, B):
    an exactly degenerate fit (A = B = 0) with nonzero edge vectors."""
    n = len(p_des)
    Mrows = np.zeros((2, 2 * n))
    for i, j in edges:
        dx, dy = p_des[i, 0] - p_des[j, 0], p_des[i, 1] - p_des[j, 1]
        # A += (x_i - x_j) dx + (y_i - y_j) dy ; B += (y_i - y_j) dx - (x_i - x_j) dy
        Mrows[0, 2 * i] += dx; Mrows[0, 2 * j] -= dx; Mrows[0, 2 * i + 1] += dy; Mrows[0, 2 * j + 1] -= dy
        Mrows[1, 2 * i + 1] += dx; Mrows[1, 2 * j + 1] -= dx; Mrows[1, 2 * i] -= dy; Mrows[1, 2 * j] += dy
    q = rng.normal(0, scale, 2 * n)
    q -= np.linalg.pinv(Mrows) @ (Mrows @ q)
    p_hat = np.column_stack([q.reshape(n, 2), rng.normal(0, 1, n)])
    return p_hat, Mrows


# ---------------------------------------------------------------------------------------- rotate_z
def test_rotate_z_is_the_matrix_rz_batched():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4, 5, 3))
    th = rng.uniform(-4, 4, 4)
    out = F.rotate_z(v, th)
    for r in range(4):
        np.testing.assert_allclose(out[r], v[r] @ Rz(th[r]).T, atol=1e-14)
    np.testing.assert_allclose(F.rotate_z(v[0], 0.3), v[0] @ Rz(0.3).T, atol=1e-14)


# ---------------------------------------------------------------------------- yaw-free fit and cost
@pytest.mark.parametrize("seed", range(6))
def test_theta_and_cost_match_generic_minimizer(seed):
    rng = np.random.default_rng(seed)
    edges, p_hat, p_des = random_case(rng, n=7)
    theta_ref, V_ref = generic_min(lambda t: cost_at(p_hat, p_des, edges, t))
    V, a, theta, A, B = F.yaw_free_terms(p_hat, p_des, edges)
    assert angle_diff(theta, theta_ref) < 1e-6
    assert abs(V - V_ref) <= 1e-10 * max(1.0, V_ref)
    # the generic minimum is below the oriented cost (theta = 0) unless theta* = 0
    assert V <= cost_at(p_hat, p_des, edges, 0.0) + 1e-12


def test_weighted_fit_matches_generic_minimizer():
    rng = np.random.default_rng(11)
    edges, p_hat, p_des = random_case(rng, n=7)
    w = rng.uniform(0.1, 1.0, len(edges))
    theta_ref, V_ref = generic_min(lambda t: cost_at(p_hat, p_des, edges, t, w))
    V, a, theta, A, B = F.yaw_free_terms(p_hat, p_des, edges, edge_weight=w)
    assert angle_diff(theta, theta_ref) < 1e-6
    assert abs(V - V_ref) <= 1e-10 * max(1.0, V_ref)
    a_ref = central_grad(lambda x: F.yaw_free_terms(x, p_des, edges, edge_weight=w)[0], p_hat)
    np.testing.assert_allclose(a, a_ref, atol=1e-6)


def test_sign_of_B_against_a_known_rotation():
    # p_hat = R_z(0.7) p^d exactly: theta* must be +0.7 (not -0.7) and the cost zero.
    rng = np.random.default_rng(3)
    edges, _, p_des = random_case(rng, n=7)
    p_hat = p_des @ Rz(0.7).T + np.array([1.0, -2.0, 0.5])
    V, a, theta, A, B = F.yaw_free_terms(p_hat, p_des, edges)
    assert angle_diff(theta, 0.7) < 1e-12 and B > 0
    assert V < 1e-24 and np.max(np.abs(a)) < 1e-12


def test_batched_equals_per_run():
    rng = np.random.default_rng(4)
    cases = [random_case(rng, n=7) for _ in range(3)]
    edges = cases[0][0]
    P = np.stack([c[1] for c in cases])
    D = np.stack([c[2] for c in cases])
    V, a, theta, A, B = F.yaw_free_terms(P, D, edges)
    assert V.shape == (3,) and a.shape == (3, 7, 3) and theta.shape == A.shape == B.shape == (3,)
    for r in range(3):
        out = F.yaw_free_terms(P[r], D[r], edges)
        for x, y in zip(out, (V[r], a[r], theta[r], A[r], B[r])):
            np.testing.assert_allclose(x, y, atol=1e-12)
    # one desired formation (N, 3) shared by every run
    V2, a2, *_ = F.yaw_free_terms(P, D[0], edges)
    np.testing.assert_allclose(a2[1], F.yaw_free_terms(P[1], D[0], edges)[1], atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_gradient_by_central_differences(seed):
    rng = np.random.default_rng(100 + seed)
    edges, p_hat, p_des = random_case(rng, n=6, graph="cycle")
    V, a, theta, A, B = F.yaw_free_terms(p_hat, p_des, edges)
    a_ref = central_grad(lambda x: F.yaw_free_terms(x, p_des, edges)[0], p_hat)
    np.testing.assert_allclose(a, a_ref, atol=1e-7)
    # envelope theorem: the gradient is the oriented one with p^d rotated by theta*
    a_or, _ = qp_clf.formation_terms(p_hat, F.rotate_z(p_des, theta), edges, 1.0)
    np.testing.assert_allclose(a, a_or, atol=1e-12)
    # and differs from the unrotated oriented gradient (the test can tell them apart)
    a_0, _ = qp_clf.formation_terms(p_hat, p_des, edges, 1.0)
    assert np.max(np.abs(a - a_0)) > 1e-3


def test_gradient_near_a_degenerate_fit():
    # |(A, B)| / S small but above the tolerance: theta* is unique, the gradient still matches central
    # differences (with a step small against |(A, B)|, since theta* turns fast there).
    rng = np.random.default_rng(7)
    edges, _, p_des = random_case(rng, n=6, graph="cycle")
    p0, _ = degenerate_estimate(rng, p_des, edges)
    p_rot = p_des @ Rz(1.1).T
    for eps in (3e-2, 1e-2):
        p_hat = p0 + eps * p_rot
        A, B, S = F.yaw_sums(p_hat, p_des, edges)
        ratio = np.hypot(A, B) / S
        assert 1.5 * F.FIT_TOL < ratio < 0.05
        V, a, theta, *_ = F.yaw_free_terms(p_hat, p_des, edges)
        theta_ref, V_ref = generic_min(lambda t: cost_at(p_hat, p_des, edges, t))
        assert angle_diff(theta, theta_ref) < 1e-6 and abs(V - V_ref) < 1e-10 * max(1, V_ref)
        h = 1e-4 * np.hypot(A, B) / max(S, 1e-300) * np.max(np.abs(p_hat))
        a_ref = central_grad(lambda x: F.yaw_free_terms(x, p_des, edges)[0], p_hat, h=max(h, 1e-8))
        np.testing.assert_allclose(a, a_ref, atol=1e-5 * max(1.0, np.max(np.abs(a))))


def test_exactly_degenerate_fit_holds_theta_and_counts():
    rng = np.random.default_rng(8)
    edges, _, p_des = random_case(rng, n=6, graph="cycle")
    p_hat, _ = degenerate_estimate(rng, p_des, edges)
    A, B, S = F.yaw_sums(p_hat, p_des, edges)
    assert S > 1.0 and np.hypot(A, B) < 1e-12 * S
    # every theta is a minimizer there: V(theta) is constant; the held theta gives that value
    vals = [cost_at(p_hat, p_des, edges, t) for t in np.linspace(-3, 3, 13)]
    assert np.ptp(vals) < 1e-10
    fit = F.YawFit(theta0=0.4)
    with np.errstate(all="raise"):  # never divides by zero
        th = fit.step(A, B, S)
    assert th == 0.4 and fit.held_count == 1
    V, a, theta, *_ = F.yaw_free_terms(p_hat, p_des, edges, theta_prev=0.4)
    assert theta == 0.4 and abs(V - vals[0]) < 1e-10
    a_held, _ = qp_clf.formation_terms(p_hat, F.rotate_z(p_des, 0.4), edges, 1.0)
    np.testing.assert_allclose(a, a_held, atol=1e-12)
    # a well-conditioned fit afterwards takes theta* and leaves the count alone
    p_good = p_des @ Rz(-0.9).T
    th2 = fit.step(*F.yaw_sums(p_good, p_des, edges))
    assert angle_diff(th2, -0.9) < 1e-12 and fit.held_count == 1
    # zero scale (all estimates on one vertical line): held, no division
    p_line = np.column_stack([np.zeros(6), np.zeros(6), np.arange(6.0)])
    with np.errstate(all="raise"):
        A0, B0, S0 = F.yaw_sums(p_line, p_des, edges)
        assert S0 == 0.0
        assert fit.step(A0, B0, S0) == th2 and fit.held_count == 2


def test_yawfit_batched_counts_per_run():
    fit = F.YawFit()
    A = np.array([1.0, 0.0, -1.0])
    B = np.array([1.0, 0.0, 0.0])
    S = np.array([2.0, 2.0, 1.0])
    th = fit.step(A, B, S)
    np.testing.assert_allclose(th, [np.pi / 4, 0.0, np.pi])
    np.testing.assert_array_equal(fit.held_count, [0, 1, 0])
    th = fit.step(np.array([0.0, 0.0, 1e-9]), np.array([1e-9, 1.0, 0.0]), np.array([2.0, 2.0, 1.0]))
    np.testing.assert_allclose(th, [np.pi / 4, np.pi / 2, np.pi])
    np.testing.assert_array_equal(fit.held_count, [1, 1, 1])


def test_tolerance_is_relative_to_the_cauchy_schwarz_scale():
    rng = np.random.default_rng(9)
    edges, p_hat, p_des = random_case(rng)
    A, B, S = F.yaw_sums(p_hat, p_des, edges)
    assert np.hypot(A, B) <= S * (1 + 1e-12)        # |(A, B)| <= S always
    # scaling estimates or desired positions scales (A, B) and S alike: the decision does not change
    for c in (1e-6, 1e6):
        A2, B2, S2 = F.yaw_sums(c * p_hat, p_des, edges)
        np.testing.assert_allclose([A2, B2, S2], [c * A, c * B, c * S], rtol=1e-12)


# --------------------------------------------------------------------- per-drone form and consensus sums
def neighbour_vectors(p, edges, i):
    nb = [j for a, b in edges for (x, j) in ((a, b), (b, a)) if x == i]
    return np.array([p[i] - p[j] for j in nb])


@pytest.mark.parametrize("graph", ["line", "cycle", "complete", "rbr"])
def test_local_contributions_sum_to_A_B_S_and_per_drone_equals_batched(graph):
    rng = np.random.default_rng(12)
    n = 7
    edges = graphs.make_graph(graph, n).edges
    p_des = circle_formation(n, 2.0) + rng.normal(0, 0.2, (n, 3))
    p_hat = rng.uniform(0, 4, (n, 3))
    A, B, S = F.yaw_sums(p_hat, p_des, edges)
    # references by their definitions, edge by edge
    A_ref = sum((p_hat[i, 0] - p_hat[j, 0]) * (p_des[i, 0] - p_des[j, 0])
                + (p_hat[i, 1] - p_hat[j, 1]) * (p_des[i, 1] - p_des[j, 1]) for i, j in edges)
    B_ref = sum((p_hat[i, 1] - p_hat[j, 1]) * (p_des[i, 0] - p_des[j, 0])
                - (p_hat[i, 0] - p_hat[j, 0]) * (p_des[i, 1] - p_des[j, 1]) for i, j in edges)
    assert abs(A - A_ref) < 1e-12 * max(1, abs(A_ref)) and abs(B - B_ref) < 1e-12 * max(1, abs(B_ref))
    loc = [F.yaw_sums_i(neighbour_vectors(p_hat, edges, i), neighbour_vectors(p_des, edges, i))
           for i in range(n)]
    np.testing.assert_allclose(np.sum(loc, axis=0), [A, B, S], rtol=1e-13, atol=1e-13)
    # per-drone a_i, b_i from own edge vectors and theta from the global sums
    V, a, theta, *_ = F.yaw_free_terms(p_hat, p_des, edges)
    gamma = 1.3
    _, b = qp_clf.formation_terms(p_hat, F.rotate_z(p_des, theta), edges, gamma)
    assert abs(b.sum() - gamma * V) < 1e-10 * max(1, V)        # sum_i b_i = gamma V, as for the oriented task
    th_i = F.fit_angle(A, B, S, 0.0)[0]
    for i in range(n):
        a_i, b_i = F.yaw_free_terms_i(neighbour_vectors(p_hat, edges, i), neighbour_vectors(p_des, edges, i),
                                      th_i, gamma)
        np.testing.assert_allclose(a_i, a[i], atol=1e-12)
        assert abs(b_i - b[i]) < 1e-12 * max(1, b[i])


def test_per_drone_batched_axes():
    rng = np.random.default_rng(13)
    rel_hat = rng.normal(size=(4, 3, 3))
    rel_des = rng.normal(size=(4, 3, 3))
    th = rng.uniform(-3, 3, 4)
    a, b = F.yaw_free_terms_i(rel_hat, rel_des, th, 1.0)
    loc = F.yaw_sums_i(rel_hat, rel_des)
    for r in range(4):
        a_r, b_r = F.yaw_free_terms_i(rel_hat[r], rel_des[r], th[r], 1.0)
        np.testing.assert_allclose(a[r], a_r, atol=1e-14)
        np.testing.assert_allclose(b[r], b_r, atol=1e-14)
        np.testing.assert_allclose([x[r] for x in loc], F.yaw_sums_i(rel_hat[r], rel_des[r]), atol=1e-14)


# ------------------------------------------------------------------------------ rotating reference
def test_desired_at_and_feedforward():
    rng = np.random.default_rng(20)
    p_des = circle_formation(7, 2.0) + rng.normal(0, 0.3, (7, 3))
    W = 0.37
    np.testing.assert_allclose(F.desired_at(p_des, W, 2.5), p_des @ Rz(W * 2.5).T, atol=1e-14)
    np.testing.assert_allclose(F.desired_at(p_des, 0.0, 9.0), p_des, atol=0)

    def centred(t):
        q = F.desired_at(p_des, W, t)
        return q - q.mean(axis=0)

    for t in (0.0, 1.3, 7.9):
        h = 1e-5
        deriv = (centred(t + h) - centred(t - h)) / (2 * h)
        np.testing.assert_allclose(F.feedforward(p_des, W, t), deriv, atol=1e-9)
    assert np.max(np.abs(F.feedforward(p_des, W, 1.0))) > 0.1
    np.testing.assert_array_equal(F.feedforward(p_des, 0.0, 3.0), np.zeros_like(p_des))
    # the feed-forward moves no centroid
    np.testing.assert_allclose(F.feedforward(p_des, W, 1.0).sum(axis=0), 0.0, atol=1e-13)
    # batched times / formations
    ts = np.array([0.5, 1.5])
    out = F.feedforward(np.stack([p_des, 2 * p_des]), W, ts)
    np.testing.assert_allclose(out[1], F.feedforward(2 * p_des, W, 1.5), atol=1e-14)
    np.testing.assert_allclose(F.desired_at(p_des, W, ts)[0], F.desired_at(p_des, W, 0.5), atol=1e-14)


def test_clf_derivative_with_feedforward_is_sum_a_dot_v():
    # Along an arbitrary smooth trajectory p_hat(t), v_i = p_hat_i' - u_ff,i is arbitrary; then
    # d/dt V(p_hat(t), p^d(t)) = sum_i a_i^T v_i for the oriented task against p^d(t).
    rng = np.random.default_rng(21)
    n = 6
    edges = graphs.make_graph("cycle", n).edges
    p_des = circle_formation(n, 2.0) + rng.normal(0, 0.3, (n, 3))
    W = 0.6
    c0, c1, c2 = rng.normal(size=(3, n, 3))
    om = rng.uniform(0.5, 2.0, (n, 3))

    def p_hat(t):
        return c0 + c1 * t + c2 * np.sin(om * t)

    def p_hat_dot(t):
        return c1 + c2 * om * np.cos(om * t)

    def V(t):
        return F.formation_cost(p_hat(t), F.desired_at(p_des, W, t), edges)

    for t in (0.2, 1.7, 4.0):
        a, _ = qp_clf.formation_terms(p_hat(t), F.desired_at(p_des, W, t), edges, 1.0)
        v = p_hat_dot(t) - F.feedforward(p_des, W, t)
        h = 1e-5
        dV = (V(t + h) - V(t - h)) / (2 * h)
        assert abs(dV - np.sum(a * v)) < 1e-7 * max(1.0, abs(dV))
        # the feed-forward term matters here (a wrong u_ff would fail the check above)
        assert abs(np.sum(a * F.feedforward(p_des, W, t))) > 1e-2


def test_formation_cost_is_the_definition():
    rng = np.random.default_rng(22)
    edges, p_hat, p_des = random_case(rng)
    assert abs(F.formation_cost(p_hat, p_des, edges) - cost_at(p_hat, p_des, edges, 0.0)) < 1e-12
    _, b = qp_clf.formation_terms(p_hat, p_des, edges, 2.0)
    assert abs(b.sum() - 2.0 * F.formation_cost(p_hat, p_des, edges)) < 1e-12


# ------------------------------------------------------------------------------------------ metric
def metric_ref(p, p_des):
    """Least-squares rotation about z of the centred desired onto the centred true positions by a generic
    minimizer, then today's normalisation: (1/N) sum_i |p~_i - R p~^d_i|."""
    pc = p - p.mean(axis=0)
    dc = p_des - p_des.mean(axis=0)
    th, _ = generic_min(lambda t: np.sum((pc - dc @ Rz(t).T) ** 2))
    return np.linalg.norm(pc - dc @ Rz(th).T, axis=1).mean(), th


@pytest.mark.parametrize("seed", range(4))
def test_formation_error_yawfree_against_generic_minimizer(seed):
    rng = np.random.default_rng(30 + seed)
    p_des = circle_formation(7, 2.0) + rng.normal(0, 0.3, (7, 3))
    p = rng.uniform(0, 4, (7, 3))
    ref, th_ref = metric_ref(p, p_des)
    # The sum of squares is flat at its minimum, so the generic minimizer finds theta to about sqrt(eps)
    # ~ 1e-8, and the mean of norms moves to first order with theta (|p~| ~ 2 m): compare at 1e-7.
    pc, dc = p - p.mean(axis=0), p_des - p_des.mean(axis=0)
    A, B, _ = F.rotation_sums(pc, dc)
    assert angle_diff(np.arctan2(B, A), th_ref) < 1e-6
    assert abs(metrics.formation_error_yawfree(p, p_des) - ref) < 1e-7


def test_formation_error_yawfree_batched_invariant_and_equal_at_zero_rotation():
    rng = np.random.default_rng(40)
    p_des = circle_formation(7, 2.0)
    P = p_des + rng.normal(0, 0.2, (3, 7, 3))
    # rotate each run so that its least-squares rotation is exactly 0
    for r in range(3):
        _, th = metric_ref(P[r], p_des)
        c = P[r].mean(axis=0)
        P[r] = (P[r] - c) @ Rz(-th).T + c
        assert abs(metric_ref(P[r], p_des)[1]) < 1e-7
    e_yf = metrics.formation_error_yawfree(P, p_des)
    assert e_yf.shape == (3,)
    np.testing.assert_allclose(e_yf, metrics.formation_error(P, p_des), atol=1e-12)
    # a rotation about z of the true positions changes formation_error, not the yaw-free one
    Q = P @ Rz(0.8).T + np.array([3.0, -1.0, 2.0])
    np.testing.assert_allclose(metrics.formation_error_yawfree(Q, p_des), e_yf, atol=1e-12)
    assert np.all(metrics.formation_error(Q, p_des) > e_yf + 0.5)


# ------------------------------------------------------------------------------------------ params
def test_params_defaults_and_validation():
    p = Params()
    assert p.formation_task == "oriented" and p.rotation_rate == 0.0
    assert Params(formation_task="yaw-free").yaw_free and not p.yaw_free
    Params(rotation_rate=-0.2)
    bad = [dict(formation_task="yawfree"), dict(rotation_rate=float("nan")), dict(rotation_rate=float("inf")),
           dict(formation_task="yaw-free", rotation_rate=0.1), dict(u_max=-1.0), dict(bearing_noise=-0.01),
           dict(u_max=float("nan")), dict(bearing_noise=float("inf"))]
    for kw in bad:
        with pytest.raises(ParamError) as exc:
            Params(**kw)
        msg = str(exc.value)
        assert "\n" not in msg and any(name in msg for name in kw)



def test_params_are_valid_by_construction_and_frozen():
    """Checked once where made: replace builds a new Params, checked again; no field can change afterwards."""
    p = Params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.dt = 1.0
    with pytest.raises(ParamError, match="dt"):
        p.replace(dt=-0.01)
    with pytest.raises(ParamError, match="rotation_rate"):
        p.replace(formation_task="yaw-free", rotation_rate=0.1)
    assert p.replace(formation_task="yaw-free").yaw_free and p.formation_task == "oriented"


def test_params_from_mapping_coerces_strings():
    assert Params.from_mapping({"formation_task": "yaw-free"}).formation_task == "yaw-free"
    assert Params.from_mapping({"rotation_rate": "0.5"}).rotation_rate == 0.5
    for bad in ({"formation_task": 3}, {"formation_task": "circle"}, {"rotation_rate": "fast"}):
        with pytest.raises(ParamError):
            Params.from_mapping(bad)


def test_check_formation_task():
    circ = circle_formation(7, 2.0)
    oriented, yaw_free = Params(), Params(formation_task="yaw-free")
    F.check_formation_task(oriented, circ)
    F.check_formation_task(yaw_free, circ)
    vertical = np.column_stack([np.full(5, 1.0), np.full(5, -2.0), np.arange(5.0)])
    F.check_formation_task(oriented, vertical)       # the oriented task is defined for any formation
    for pd in (vertical, vertical + 1e-13 * np.arange(15).reshape(5, 3)):
        with pytest.raises(ParamError) as exc:
            F.check_formation_task(yaw_free, pd)
        assert "\n" not in str(exc.value)
    with pytest.raises(ParamError, match="formation_task"):   # an unknown task: refused where Params is made
        Params(formation_task="sideways")
    F.check_formation_task(yaw_free, vertical + np.array([[1e-3, 0, 0]] + [[0, 0, 0]] * 4))