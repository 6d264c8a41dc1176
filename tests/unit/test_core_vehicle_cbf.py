"""Safety filter for the vehicle (core/vehicle_cbf.py): today's CBF bit for bit with the integrator; for the lag
model the next step's barrier against its affine lower bound under the lag's exact steps, the per-drone QP
against SLSQP on constraints built from the lag's own step, braking feasibility, and closed loops where today's
CBF lets a pair below D_s and this one not, also under adversarial chattering commands."""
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


def random_pair(rng):
    rel = rng.standard_normal(3)
    rel *= rng.uniform(0.30, 1.5) / np.linalg.norm(rel)
    return rel, rng.standard_normal(3) * rng.uniform(0.05, 1.5)


@pytest.mark.parametrize("dt", [0.0025, 0.01, 0.02])
def test_next_step_barrier_is_above_its_affine_lower_bound_for_every_flight(dt):
    """h at t + dt, from the two drones' exact lag steps, against h0 + G^T dr + rhat0^T dw - E (both drones
    fly any command, from gentle to saturating the lag), near D_s, at the kink of phi and far from it."""
    rng = np.random.default_rng(2)
    model = VH.Lag(VH.TAU_DEFAULT, VH.A_MAX_DEFAULT)
    _, a_b = VC.braking_budget(model, dt)
    M = 20000
    rel = rng.standard_normal((M, 3))
    gap = np.concatenate([rng.uniform(0.0, 1.2, M // 3),                              # anywhere
                          2 * a_b / GAMMA_C ** 2 + rng.uniform(-1e-3, 1e-3, M // 3),  # at the kink of phi
                          rng.uniform(0.0, 2e-3, M - 2 * (M // 3))])                  # just outside D_s
    rel *= ((D_S + gap) / np.linalg.norm(rel, axis=1))[:, None]
    rel_v = rng.standard_normal((M, 3)) * rng.uniform(0.05, 1.5, (M, 1))
    p_i, v_i = rng.standard_normal((M, 3)), rng.standard_normal((M, 3)) * 0.7
    p_j, v_j = p_i + rel, v_i + rel_v
    jump = lambda: rng.standard_normal((M, 3)) * rng.choice([0.05, 0.3, 1.5], (M, 1))   # noqa: E731
    pi1, vi1 = model.step(p_i, v_i, v_i + jump(), dt)
    pj1, vj1 = model.step(p_j, v_j, v_j + jump(), dt)
    h_next = VC.barrier(pj1 - pi1, vj1 - vi1, D_S, a_b, GAMMA_C)
    h0, G, rhat0, E = VC.drift_bound(model, rel, rel_v, D_S, a_b, GAMMA_C, dt)
    dr = (pj1 - p_j - dt * v_j) - (pi1 - p_i - dt * v_i)
    dw = (vj1 - v_j) - (vi1 - v_i)
    slack = h_next - (h0 + np.sum(G * dr, -1) + np.sum(rhat0 * dw, -1) - E)
    assert slack.min() >= -1e-12
    # and it is tight: E is of the order of the step's second-order terms, not a wide margin
    assert np.median(slack) < 2 * model.a_max * dt * dt / D_S


def test_braking_keeps_the_share_whenever_h_is_nonnegative():
    rng = np.random.default_rng(3)
    model, dt = VH.Lag(0.16, 3.1), 0.01
    _, a_b = VC.braking_budget(model, dt)
    hw = VC.box_half_width(model)
    checked = 0
    for _ in range(2000):
        rel, rel_v = random_pair(rng)
        v_i = rng.standard_normal(3)
        if VC.barrier(rel, rel_v, D_S, a_b, GAMMA_C) < 0:
            continue
        A, b = VC.lag_constraints(model, rel[None], rel_v[None], v_i, D_S, GAMMA_C, dt)
        u_brake = v_i - hw * rel / np.linalg.norm(rel)            # braking along -rhat, inside the box
        assert A[0] @ u_brake <= b[0] + 1e-12
        checked += 1
    assert checked > 500


def slsqp_filter(model, u0, v_i, rels, rel_vs, dt):
    """min |u - u0|^2 over each neighbour's share G^T dp_i + rhat0^T dv_i <= beta, with (dp_i, dv_i) of the lag's
    own step under u (not the filter's rows), and the box."""
    G, rhat0, beta = VC.shares(model, rels, rel_vs, D_S, GAMMA_C, dt)
    hw = VC.box_half_width(model)

    def share(u, k):
        dp, v1 = model.step(np.zeros(3), v_i, u, dt)
        return beta[k] - (G[k] @ (dp - dt * v_i) + rhat0[k] @ (v1 - v_i))

    cons = [{"type": "ineq", "fun": (lambda u, k=k: share(u, k))} for k in range(len(rels))]
    cons.append({"type": "ineq", "fun": lambda u: np.concatenate([hw - (u - v_i), hw + (u - v_i)])})
    res = minimize(lambda u: np.sum((u - u0) ** 2), v_i.copy(), constraints=cons, method="SLSQP",
                   options={"ftol": 1e-14, "maxiter": 500})
    return res, cons


def test_lag_filter_qp_matches_slsqp_on_random_cases():
    rng = np.random.default_rng(4)
    model, dt = VH.Lag(0.2, 2.0), 0.01
    compared = 0
    for _ in range(3000):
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
        res, cons = slsqp_filter(model, u0, v_i, rels, rel_vs, dt)
        for con in cons:
            assert np.all(con["fun"](u) >= -1e-10) and np.all(con["fun"](res.x) >= -1e-8)
        assert np.sum((u - u0) ** 2) <= res.fun + 1e-7
        np.testing.assert_allclose(u, res.x, atol=1e-5)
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


def orbiting_pair(dt, seconds=1.5, seed=0):
    """An adversarial pair on the lag with the fitted defaults: the two drones orbit their centre at 0.3 m/s
    while their commands press them together at u_max = 1 m/s, with a random jump of up to 0.5 m/s per axis at
    every step (AS's chatter near the barrier); the smallest distance over the run. A filter that puts the
    condition on h' at the start of the step (not on h at its end) lets this pair 0.1-0.3 mm inside D_s."""
    rng = np.random.default_rng(seed)
    model = VH.Lag(VH.TAU_DEFAULT, VH.A_MAX_DEFAULT)
    p = np.array([[0.25, 0.0, 0.0], [-0.25, 0.0, 0.001]])
    v = np.zeros_like(p)
    dmin = np.inf
    for _ in range(int(round(seconds / dt))):
        out = (p - p.mean(axis=0)) / np.linalg.norm(p - p.mean(axis=0), axis=1, keepdims=True)
        u = 0.3 * np.cross([0.0, 0.0, 1.0], out) - out + 0.5 * rng.uniform(-1, 1, p.shape)
        u *= np.minimum(1.0, 1.0 / np.linalg.norm(u, axis=1, keepdims=True))
        u = VC.vehicle_cbf_filter(model, u, p, v, D_S, GAMMA_C, R_PROX, dt)[0]
        p, v = model.step(p, v, u, dt)
        dmin = min(dmin, float(np.linalg.norm(p[1] - p[0])))
    return dmin


@pytest.mark.parametrize("dt", [0.005, 0.01, 0.02])
def test_vehicle_filter_holds_an_orbiting_pair_pressed_together_with_chatter(dt):
    """The discrete closed loop of the lag never gets below D_s, and not far above it either (the bound's
    conservatism costs less than a millimetre)."""
    assert D_S <= orbiting_pair(dt) < D_S + 1e-3


@pytest.mark.parametrize("dt", [0.01, 0.02])
def test_vehicle_filter_holds_head_on_at_u_max_with_the_fitted_defaults(dt):
    assert closed_loop("vehicle", HEAD_ON, VH.TAU_DEFAULT, VH.A_MAX_DEFAULT, dt, seconds=3.0) >= D_S


def test_the_rotorpy_filter_is_the_fitted_lag_at_ds_plus_the_measured_margin():
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.core.rotorpy_vehicle import FILTER_MARGIN

    assert VC.filter_distance(Params(vehicle="lag")) == VC.filter_distance(Params()) == D_S
    assert VC.filter_distance(Params(vehicle="rotorpy")) == D_S + FILTER_MARGIN and FILTER_MARGIN > 0
    model = VC.filter_model(Params(vehicle="rotorpy"))
    assert isinstance(model, VH.Lag) and (model.tau, model.a_max) == (VH.TAU_DEFAULT, VH.A_MAX_DEFAULT)
