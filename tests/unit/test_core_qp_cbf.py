"""Closed-form QP (28), CLF-only input and the CBF filter against scipy's SLSQP (independent solver)."""
import numpy as np
import pytest
from scipy.optimize import minimize

from bearing_as_agent.core import cbf, graphs, metrics, qp_clf


def slsqp_as(a, b, c, k, eta):
    n = a.shape[0]

    def cost(x):
        u = x.reshape(n, 3)
        cu = np.sum(c * (u - k * c), axis=1)
        perp = u - np.sum(c * u, axis=1, keepdims=True) * c
        return 0.5 * np.sum(cu ** 2 + eta * np.sum(perp ** 2, axis=1))

    cons = [{"type": "ineq", "fun": lambda x: -(np.sum(a * x.reshape(n, 3)) + b.sum()),
             "jac": lambda x: -a.reshape(-1)}]
    r = minimize(cost, np.zeros(3 * n), constraints=cons, method="SLSQP",
                 options={"ftol": 1e-14, "maxiter": 500})
    return r.x.reshape(n, 3)


def random_instance(rng, n=5, zero_c=False):
    g = graphs.cycle(n)
    p_hat = rng.uniform(0, 3, (n, 3))
    p_des = rng.uniform(0, 3, (n, 3))
    a, b = qp_clf.formation_terms(p_hat, p_des, g.edges, 1.0)
    c = rng.standard_normal((n, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    if zero_c:
        c[rng.integers(n)] = 0.0
    return g, p_hat, p_des, a, b, c


def test_formation_terms_match_definition():
    rng = np.random.default_rng(20)
    g, p_hat, p_des, a, b, _ = random_instance(rng, 6)
    e = p_hat - p_des
    for i in range(6):
        nb = g.neighbors[i]
        np.testing.assert_allclose(a[i], sum(e[i] - e[j] for j in nb))
        np.testing.assert_allclose(b[i], 0.25 * sum(np.sum((e[i] - e[j]) ** 2) for j in nb))
        ai, bi = qp_clf.formation_terms_i(e[i], e[nb], 1.0)
        np.testing.assert_allclose(ai, a[i]); np.testing.assert_allclose(bi, b[i])


def test_as_qp_closed_form_vs_slsqp_both_cases():
    rng = np.random.default_rng(21)
    k, eta = 0.2, 0.01
    seen = {"active": 0, "inactive": 0}
    for trial in range(40):
        g, p_hat, p_des, a, b, c = random_instance(rng, 5, zero_c=trial % 3 == 0)
        if trial % 2:
            # make the constraint inactive at the unconstrained optimum: point c against a, shrink b
            c = -a / np.linalg.norm(a, axis=1, keepdims=True)
            b = 1e-3 * b
        u, lam = qp_clf.as_input(a, b, c, k, eta)
        ref = slsqp_as(a, b, c, k, eta)
        np.testing.assert_allclose(u, ref, atol=2e-5 * max(1.0, np.abs(ref).max()))
        seen["active" if lam > 0 else "inactive"] += 1
        # KKT: stationarity with multiplier lam, feasibility
        assert np.sum(a * u) + b.sum() <= 1e-9 * (1 + np.abs(b).sum())
        Hu = np.sum(c * u, 1, keepdims=True) * c + eta * (u - np.sum(c * u, 1, keepdims=True) * c)
        np.testing.assert_allclose(Hu - k * c + lam * a, 0.0, atol=1e-9)
    assert seen["active"] >= 5 and seen["inactive"] >= 5


def test_as_qp_sden_zero_gives_unconstrained_optimum():
    c = np.array([[1.0, 0, 0], [0, 0, 0]])
    a = np.zeros((2, 3))
    u, lam = qp_clf.as_input(a, np.zeros(2), c, 0.2, 0.01)
    np.testing.assert_allclose(u, [[0.2, 0, 0], [0, 0, 0]])
    assert lam == 0.0


def test_per_drone_pieces_reassemble():
    rng = np.random.default_rng(22)
    _, _, _, a, b, c = random_instance(rng, 6)
    u, _ = qp_clf.as_input(a, b, c, 0.2, 0.01)
    Hc, Ha, num, den = qp_clf.as_terms(a, b, c, 0.2, 0.01)
    for i in range(6):
        ui = qp_clf.as_input_from_sums(Hc[i], Ha[i], num.sum(), den.sum(), 0.2, eps=1e-12)
        np.testing.assert_allclose(ui, u[i], atol=1e-12)
    # a tiny or negative consensus estimate of S_den is floored at eps
    ui = qp_clf.as_input_from_sums(Hc[0], Ha[0], 1.0, -3.0, 0.2, eps=1e-3)
    np.testing.assert_allclose(ui, 0.2 * Hc[0] - 1e3 * Ha[0])


def test_clf_only_vs_slsqp():
    rng = np.random.default_rng(23)
    for trial in range(20):
        _, _, _, a, b, _ = random_instance(rng, 5)
        if trial % 2:
            b = -b        # not a CLF instance, but exercises the inactive branch of the formula
        u = qp_clf.clf_input(a, b)
        n = a.shape[0]
        r = minimize(lambda x: 0.5 * x @ x, np.zeros(3 * n), method="SLSQP",
                     constraints=[{"type": "ineq", "fun": lambda x: -(a.reshape(-1) @ x + b.sum())}],
                     options={"ftol": 1e-14})
        np.testing.assert_allclose(u, r.x.reshape(n, 3), atol=1e-6)


def slsqp_proj(u0, A, b):
    r = minimize(lambda x: np.sum((x - u0) ** 2), u0.copy(), method="SLSQP",
                 constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
                 options={"ftol": 1e-15, "maxiter": 500})
    return r.x, r.success and np.all(A @ r.x <= b + 1e-7)


def assert_kkt(u, u0, A, b):
    """Optimality certificate of the projection: feasible, u0 - u = A_act^T lam with lam >= 0 (NNLS)."""
    from scipy.optimize import nnls
    assert np.all(A @ u <= b + 1e-9)
    act = np.abs(A @ u - b) < 1e-7
    if not act.any():
        np.testing.assert_allclose(u, u0, atol=1e-12)
        return
    lam, res = nnls(A[act].T, u0 - u)
    assert res < 1e-7 * (1 + np.linalg.norm(u0 - u))


def test_halfspace_qp_vs_slsqp():
    rng = np.random.default_rng(24)
    counts = {1: 0, 2: 0, 3: 0, 0: 0}
    n_ok = 0
    for trial in range(300):
        K = rng.integers(1, 7)
        A = rng.standard_normal((K, 3))
        b = rng.uniform(-1.0, 1.0, K)
        x_feas = rng.standard_normal(3) * 0.3       # make sure it is feasible
        b = np.maximum(b, A @ x_feas + 0.01)
        u0 = rng.standard_normal(3) * 3
        u, active, infeas = cbf.solve_halfspace_qp(u0, A, b)
        assert not infeas
        assert_kkt(u, u0, A, b)
        ref, ok = slsqp_proj(u0, A, b)
        if ok:                                # SLSQP occasionally fails to converge; KKT above is exact
            np.testing.assert_allclose(u, ref, atol=1e-6)
            n_ok += 1
        assert active == bool(np.any(A @ u0 > b + 1e-9))
        counts[int(np.sum(np.abs(A @ u - b) < 1e-8))] += 1
    assert n_ok > 150                 # compared against SLSQP where it converged
    assert counts[1] > 10 and counts[2] > 10 and counts[3] > 3     # every active-set size exercised
    # batched call = one at a time
    A = rng.standard_normal((4, 5, 6, 3)); b = rng.uniform(0.1, 1, (4, 5, 6)); u0 = 3 * rng.standard_normal((4, 5, 3))
    ub, _, _ = cbf.solve_halfspace_qp(u0, A, b)
    for x in range(4):
        for y in range(5):
            np.testing.assert_allclose(ub[x, y], cbf.solve_halfspace_qp(u0[x, y], A[x, y], b[x, y])[0], atol=1e-12)


def test_infeasible_gives_least_violating_and_is_flagged():
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    b = np.array([-1.0, -1.0])          # x <= -1 and x >= 1
    u, active, infeas = cbf.solve_halfspace_qp(np.array([0.3, 2.0, -1.0]), A, b)
    assert infeas and active
    np.testing.assert_allclose(u, [0.0, 2.0, -1.0], atol=1e-6)   # equal violation 1, nearest to u0


def test_cbf_filter_per_drone_matches_slsqp():
    rng = np.random.default_rng(25)
    n = 5
    p = rng.uniform(0, 1.5, (n, 3))
    u_nom = rng.standard_normal((n, 3))
    u, active, infeas = cbf.cbf_filter(u_nom, p, 0.3, 10.0, 2.0)
    for i in range(n):
        rows = [j for j in range(n) if j != i and np.linalg.norm(p[j] - p[i]) < 2.0]
        rel = p[rows] - p[i]
        A = 2 * rel
        b = 0.5 * 10.0 * (np.sum(rel ** 2, 1) - 0.09)
        if np.all(b >= 0):
            ref, ok = slsqp_proj(u_nom[i], A, b)
            np.testing.assert_allclose(u[i], ref, atol=1e-6)



@pytest.mark.parametrize("seed", range(40))
def test_violated_i_fast_matches_cbf_filter_i(seed):
    rng = np.random.default_rng(seed)
    P = int(rng.integers(1, 5))
    rel = rng.normal(size=(P, 3)) * 0.6
    u = rng.normal(size=3) * 2.0
    _, active, _ = cbf.cbf_filter_i(u, rel, 0.3, 10.0)
    assert cbf.violated_i_fast(u.tolist(), rel.tolist(), 0.3, 10.0) == bool(np.any(active))

def test_cbf_filter_i_fast_equals_cbf_filter_i_bit_for_bit():
    """The plain-float first two stages against the numpy solver: the same input, active and infeasible flags
    when they answer (one or a pair of active constraints), None when the solver needs the triples or the
    least-violating input; mixed magnitudes, drones near the safety distance, several rows violated."""
    assert cbf.einsum3_order_holds()          # this machine's numpy adds an einsum over 3 as (x + z) + y
    rng = np.random.default_rng(11)
    answered = fallback = pairs = 0
    for trial in range(1500):
        P = int(rng.integers(1, 7))
        rel = rng.normal(size=(P, 3)) * 10.0 ** rng.uniform(-1.5, 0.5, size=(P, 1))
        u = rng.normal(size=3) * 10.0 ** rng.uniform(-2, 1.5)
        if trial % 5 == 0:
            rel[0] = rel[0] / np.linalg.norm(rel[0]) * 0.3 * (1 + 1e-9 * rng.normal())   # on the boundary
        d_safe, gamma_c = (0.3, 10.0) if trial % 3 else (rng.uniform(0.1, 0.5), rng.uniform(1.0, 20.0))
        ref_u, ref_active, ref_infeasible = cbf.cbf_filter_i(u, rel, d_safe, gamma_c)
        fast = cbf.cbf_filter_i_fast(u.tolist(), rel.tolist(), d_safe, gamma_c)
        if fast is None:
            fallback += 1
            continue
        answered += 1
        fu, factive, finfeasible = fast
        assert [x.hex() for x in fu] == [float(x).hex() for x in ref_u]
        assert factive == bool(np.any(ref_active)) and finfeasible == bool(np.any(ref_infeasible)) is False
        A, b = cbf.constraints(rel, d_safe, gamma_c)
        tight = np.abs(A @ ref_u - b) <= 1e-7 * (1.0 + np.abs(b))
        pairs += int(factive and tight.sum() >= 2)    # the answer of a pair of active constraints
    assert answered > 500 and fallback > 50 and pairs > 20     # every branch was exercised


def test_cbf_filter_i_fast_triples_equal_cbf_filter_i_bit_for_bit():
    """The plain-float third stage (three active constraints) against the numpy solver: drones boxed in by
    3-10 neighbours near the safety distance, the nominal input pushing into them, so that most answers need a
    triple; the same input in hex, or None exactly where the numpy solver falls back to the least-violating
    input or has more rows than the fast form takes."""
    assert cbf.einsum3_order_holds()
    rng = np.random.default_rng(5)
    triples = fallback = 0
    for trial in range(1500):
        P = int(rng.integers(3, cbf.FAST_TRIPLES_MAX_ROWS + 3))
        d = rng.normal(size=(P, 3))
        rel = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.3, 0.6, size=(P, 1))
        u = -rel.mean(axis=0) * rng.uniform(-5.0, 40.0) + rng.normal(size=3) * 10.0 ** rng.uniform(-2, 1)
        d_safe, gamma_c = (0.3, 10.0) if trial % 3 else (rng.uniform(0.1, 0.3), rng.uniform(1.0, 20.0))
        ref_u, ref_active, ref_infeasible = cbf.cbf_filter_i(u, rel, d_safe, gamma_c)
        fast = cbf.cbf_filter_i_fast(u.tolist(), rel.tolist(), d_safe, gamma_c)
        if fast is None:
            assert bool(np.any(ref_infeasible)) or P > cbf.FAST_TRIPLES_MAX_ROWS
            fallback += 1
            continue
        fu, factive, finfeasible = fast
        assert [x.hex() for x in fu] == [float(x).hex() for x in ref_u], (trial, P)
        assert factive == bool(np.any(ref_active)) and finfeasible is False and not np.any(ref_infeasible)
        A, b = cbf.constraints(rel, d_safe, gamma_c)
        triples += int((np.abs(A @ ref_u - b) <= 1e-7 * (1.0 + np.abs(b))).sum() >= 3)
    assert triples > 100 and fallback > 20, (triples, fallback)     # both branches were exercised


def test_two_drones_head_on_never_closer_than_safety_distance():
    d_safe, gamma_c, dt = 0.3, 10.0, 0.01
    p = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    dmin = np.inf
    for _ in range(2000):
        u_nom = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
        u, active, infeas = cbf.cbf_filter(u_nom, p, d_safe, gamma_c, 2.0)
        assert not infeas.any()
        p = p + dt * u
        dmin = min(dmin, np.linalg.norm(p[1] - p[0]))
    assert dmin >= d_safe - 1e-12
    assert dmin < d_safe + 0.02          # the filter lets them come close, it does not freeze them early


def test_metrics_translation_removed():
    rng = np.random.default_rng(26)
    p = rng.standard_normal((3, 7, 3))
    p_hat = p + np.array([1.0, -2.0, 0.5])
    assert np.allclose(metrics.estimation_error(p_hat, p), 0.0)
    e = rng.standard_normal((7, 3))
    ref = np.mean([np.linalg.norm(e[i] - e.mean(0)) for i in range(7)])
    np.testing.assert_allclose(metrics.estimation_error(p[0] + e, p[0]), ref)
    np.testing.assert_allclose(metrics.formation_error(p[0] + e + 3.0, p[0]), ref)


def test_cbf_filter_fast_precheck_equals_reference():
    rng = np.random.default_rng(27)
    p = rng.uniform(0, 1.2, (6, 7, 3))
    u_nom = rng.standard_normal((6, 7, 3))
    u, a, f = cbf.cbf_filter(u_nom, p, 0.3, 10.0, 2.0)
    ur, ar, fr = cbf.cbf_filter_reference(u_nom, p, 0.3, 10.0, 2.0)
    np.testing.assert_allclose(u, ur, atol=1e-12)
    assert (a == ar).all() and (f == fr).all() and a.any()
