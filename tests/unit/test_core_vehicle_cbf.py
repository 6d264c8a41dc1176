"""Safety filter for the vehicle (core/vehicle_cbf.py): today's CBF bit for bit with the integrator; for the lag
model the barrier's derivative against finite differences, the per-drone QP against SLSQP on the same
constraints, braking feasibility, and a closed loop where today's CBF lets a pair below D_s and this one not."""
import numpy as np
import pytest
from scipy.optimize import minimize

from bearing_as_agent.core import cbf as CBF
from bearing_as_agent.core import vehicle as VH
from bearing_as_agent.core import vehicle_cbf as VC

D_S, GAMMA_C, R_PROX = 0.3, 10.0, 2.0


def test_integrator_is_todays_cbf_bit_for_bit():
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 1.5, (20, 7, 3))               # crowded: many active and some infeasible instances
    u = rng.standard_normal((20, 7, 3))
    v = rng.standard_normal((20, 7, 3))
    got = VC.vehicle_cbf_filter(VH.Integrator(), u, p, v, D_S, GAMMA_C, R_PROX, 0.01)
    want = CBF.cbf_filter(u, p, D_S, GAMMA_C, R_PROX)
    assert want[1].any()
    for g, w in zip(got, want):
        assert np.array_equal(g, w)


def h_fd(rel, rel_v, acc_rel, a_b, t, d_b=D_S):
    """h along the relative double-integrator flow for time t (the barrier's own definition, no derivative)."""
    r = rel + rel_v * t + 0.5 * acc_rel * t * t
    w = rel_v + acc_rel * t
    d = np.linalg.norm(r)
    x = d - d_b
    phi = min(np.sqrt(2 * a_b * max(x, 0.0)), GAMMA_C * x)
    return phi + r @ w / d


def random_pair(rng):
    rel = rng.standard_normal(3)
    rel *= rng.uniform(0.32, 1.5) / np.linalg.norm(rel)
    return rel, rng.standard_normal(3) * rng.uniform(0.05, 1.5)


def test_barrier_derivative_matches_finite_differences():
    rng = np.random.default_rng(2)
    a_b, eps = 1.1, 1e-6
    for _ in range(200):
        rel, rel_v = random_pair(rng)
        acc = rng.standard_normal(3) * 2          # a_j - a_i
        h, c, rhat = VC.barrier(rel, rel_v, D_S, a_b, GAMMA_C)
        assert h == pytest.approx(h_fd(rel, rel_v, acc, a_b, 0.0), abs=1e-12)
        fd = (h_fd(rel, rel_v, acc, a_b, eps) - h_fd(rel, rel_v, acc, a_b, -eps)) / (2 * eps)
        assert rhat @ acc + c == pytest.approx(fd, rel=1e-5, abs=1e-5)


def test_braking_satisfies_the_row_whenever_h_is_nonnegative():
    rng = np.random.default_rng(3)
    model, dt = VH.Lag(0.16, 3.1), 0.01
    tau_d, a_b = VC.braking_budget(model, dt)
    checked = 0
    for _ in range(2000):
        rel, rel_v = random_pair(rng)
        v_i = rng.standard_normal(3)
        h, c, rhat = VC.barrier(rel, rel_v, D_S, a_b, GAMMA_C)
        if h < 0:
            continue
        A, b = VC.lag_constraints(rel[None], rel_v[None], v_i, D_S, GAMMA_C, tau_d, a_b)
        u_brake = v_i - tau_d * a_b * rhat                        # a_i = -a_b rhat, inside the box
        assert A[0] @ u_brake <= b[0] + 1e-12
        assert np.abs(u_brake - v_i).max() <= tau_d * a_b + 1e-15
        checked += 1
    assert checked > 500


def slsqp_filter(u0, v_i, rels, rel_vs, tau_d, a_b, d_b=D_S):
    """min |u - u0|^2 with, per neighbour, h' + gamma_c h >= 0 under the mirror split (a_j = -a_i, so the
    relative acceleration is -2 a_i) with h' by central differences of h along the flow, and the box."""
    eps = 1e-5

    def pair(u, rel, rel_v):
        acc = -2.0 * (u - v_i) / tau_d
        dh = (h_fd(rel, rel_v, acc, a_b, eps, d_b) - h_fd(rel, rel_v, acc, a_b, -eps, d_b)) / (2 * eps)
        return 0.5 * (dh + GAMMA_C * h_fd(rel, rel_v, acc, a_b, 0.0, d_b))

    cons = [{"type": "ineq", "fun": (lambda u, r=r, w=w: pair(u, r, w))} for r, w in zip(rels, rel_vs)]
    cons.append({"type": "ineq", "fun": lambda u: np.concatenate([tau_d * a_b - (u - v_i), tau_d * a_b + (u - v_i)])})
    res = minimize(lambda u: np.sum((u - u0) ** 2), v_i.copy(), constraints=cons, method="SLSQP",
                   options={"ftol": 1e-12, "maxiter": 500})
    return res, cons


def test_lag_filter_qp_matches_slsqp_on_random_cases():
    rng = np.random.default_rng(4)
    model, dt = VH.Lag(0.2, 2.0), 0.01
    tau_d, a_b = VC.braking_budget(model, dt)
    compared = 0
    for _ in range(2000):
        if compared == 30:
            break
        K = rng.integers(1, 4)
        pairs = [random_pair(rng) for _ in range(K)]
        rels, rel_vs = np.array([q[0] for q in pairs]), np.array([q[1] for q in pairs])
        v_i = rng.standard_normal(3) * 0.5
        u0 = v_i + rng.standard_normal(3) * 0.3       # mostly unsaturated nominal commands
        u, active, infeasible = VC.lag_filter_i(model, u0, v_i, rels, rel_vs, D_S, GAMMA_C, dt)
        if not active or infeasible:
            continue
        # the filter's barrier sits at D_s + its discrete margin (core/vehicle_cbf.py, "Discrete margin")
        res, cons = slsqp_filter(u0, v_i, rels, rel_vs, tau_d, a_b, D_S + VC.step_margin(model, GAMMA_C, dt))
        # SLSQP stops on the finite differences' noise ("positive directional derivative") near its optimum,
        # so compare what matters: both points satisfy the independently built constraints, same cost, same u
        for con in cons:
            assert np.all(con["fun"](u) >= -1e-7) and np.all(con["fun"](res.x) >= -1e-7)
        assert np.sum((u - u0) ** 2) <= res.fun + 1e-7
        np.testing.assert_allclose(u, res.x, atol=1e-4)
        compared += 1
    assert compared == 30


def test_lag_filter_passes_a_safe_nominal_command_and_is_batched():
    rng = np.random.default_rng(5)
    model = VH.Lag(0.16, 3.1)
    p = rng.uniform(0, 2.0, (6, 5, 3))
    v = rng.standard_normal((6, 5, 3)) * 0.5
    u_nom = rng.standard_normal((6, 5, 3))
    u, active, infeasible = VC.vehicle_cbf_filter(model, u_nom, p, v, D_S, GAMMA_C, R_PROX, 0.01)
    assert active.any() and not active.all()
    assert np.array_equal(u[~active], u_nom[~active])
    oth = CBF.other_drones(5)
    for r in range(6):
        for i in range(5):
            rel, rel_v = p[r, oth[i]] - p[r, i], v[r, oth[i]] - v[r, i]
            mask = np.sum(rel * rel, -1) < R_PROX ** 2
            ui, ai, fi = VC.lag_filter_i(model, u_nom[r, i], v[r, i], rel, rel_v, D_S, GAMMA_C, 0.01, mask)
            np.testing.assert_allclose(u[r, i], ui, atol=1e-12)
            assert ai == active[r, i] and fi == infeasible[r, i]


def closed_loop(filt, p0, tau=0.2, a_max=2.0, dt=0.01, seconds=8.0, u_max=1.0):
    """Drones swap places (each flies to minus its start at up to u_max) on the lag model; the smallest pairwise
    distance over the run."""
    model = VH.Lag(tau, a_max)
    p, v, goals = p0.copy(), np.zeros_like(p0), -p0
    I, J = np.triu_indices(len(p0), 1)
    dmin = np.inf
    for _ in range(int(round(seconds / dt))):
        e = goals - p
        u = e * np.minimum(1.0, u_max / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-12))
        if filt == "today":
            u = CBF.cbf_filter(u, p, D_S, GAMMA_C, R_PROX)[0]
        else:
            u = VC.vehicle_cbf_filter(model, u, p, v, D_S, GAMMA_C, R_PROX, dt)[0]
        p, v = model.step(p, v, u, dt)
        dmin = min(dmin, float(np.linalg.norm(p[I] - p[J], axis=1).min()))
    return dmin


HEAD_ON = np.array([[-1.5, 0.0, 0.0], [1.5, 0.02, 0.0]])
ANG = 2 * np.pi / 3 * np.arange(3)
THREE = np.stack([1.5 * np.cos(ANG), 1.5 * np.sin(ANG), [0.0, 0.0, 0.01]], axis=1)


@pytest.mark.parametrize("p0", [HEAD_ON, THREE], ids=["two-head-on", "three-swap"])
def test_todays_cbf_lets_the_lag_below_ds_and_the_vehicle_filter_does_not(p0):
    assert closed_loop("today", p0) < 0.8 * D_S
    assert closed_loop("vehicle", p0) >= D_S


@pytest.mark.parametrize("dt", [0.0025, 0.02])
def test_vehicle_filter_holds_at_other_steps_and_the_fitted_defaults(dt):
    assert closed_loop("vehicle", THREE, VH.TAU_DEFAULT, VH.A_MAX_DEFAULT, dt) >= D_S
