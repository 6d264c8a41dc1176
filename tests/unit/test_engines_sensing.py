"""The centralized engine's sensing model (docs/method.md, "Sensing constraints") against independent
computations: the forced sensing path against the unlimited law at F = 360, R_s = 0; one step of a 120 deg
camera against the per-drone forms of core.sensing, core.observer and core.qp_clf; the yaw-rate limit; drones
that see nothing; a sensing framework that loses rigidity."""
from __future__ import annotations

import numpy as np
import pytest

from bearing_as_agent.core import active_sensing as AS
from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core import sensing as SEN
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_sim.engines.centralized import BatchSim, simulate, simulate_many

SENSING_KEYS = ("sensing_edges", "sensing_rigid", "sensing_edges_mean", "rigid_fraction", "psi_final")


def batch(graph, params, method, seeds=(0, 1, 2), **options):
    return BatchSim([graph] * len(seeds), [method] * len(seeds), list(seeds), params, record_every=10,
                    compiled=False, **options)


@pytest.mark.parametrize("profile", [{}, {"u_max": 1.0, "bearing_noise": 0.01}])
def test_forced_sensing_path_reproduces_the_unlimited_law(profile):
    """F = 360, R_s = 0: every weight is 1 and every derivative 0, so the sensing path (headings, W_k, the
    weighted gradient) gives the unlimited law's results; one batch mixes three graphs (edge mask) and both
    methods."""
    P = Params(duration=3.0, **profile)
    jobs = [(make_graph(g, 7), m, [0, 1]) for g in ("cycle", "rbr", "complete") for m in ("as", "clf")]
    plain = simulate_many(jobs, P, record_every=10)
    forced = simulate_many(jobs, P, record_every=10, sensing=True)
    for (g, _, _), a, b in zip(jobs, plain, forced):
        assert not any(k in a for k in SENSING_KEYS)           # the bypass records no sensing series
        for key, val in a.items():
            np.testing.assert_allclose(b[key], val, rtol=0, atol=1e-12, err_msg=key)
        np.testing.assert_array_equal(b["sensing_edges"], g.m)  # every edge is seen, always
        rigid = float(g.name != "cycle")                         # C7: 14 < 3N - 4 = 17
        np.testing.assert_array_equal(b["rigid_fraction"], rigid)


def _neighbours(edges, i):
    """Drone i's neighbours in sorted order, the edge indices and the sign that turns beta_k into beta_ij."""
    nb, ks, sg = [], [], []
    for k, (a, b) in enumerate(edges):
        if a == i:
            nb.append(b), ks.append(k), sg.append(1.0)
        elif b == i:
            nb.append(a), ks.append(k), sg.append(-1.0)
    return np.array(nb), np.array(ks), np.array(sg)


@pytest.mark.parametrize("method, yaw_law", [("as", "gradient"), ("as", "centroid"), ("clf", "gradient")])
def test_one_step_of_a_limited_camera_is_the_core_formulas(method, yaw_law):
    """F = 120, R_s = 5 after 40 steps (headings and W have moved): u, omega and the next state from the
    per-drone forms (core.sensing.*_i, observer (8) written out, the Gramian (9) with W_k = 1/2 (w_ij + w_ji));
    AS with either heading law (yaw_law), CLF-only with its centroid law."""
    g = make_graph("rbr", 7)
    P = Params(duration=2.0, fov=120.0, sensing_range=5.0, cbf=False, yaw_law=yaw_law)
    sim = batch(g, P, method, exact=True)
    for _ in range(40):
        sim.step()
    psi0, p0, ph0, W0 = sim.psi.copy(), sim.p.copy(), sim.p_hat.copy(), sim.W.copy()
    sim.measure()
    sim.rates()
    sim.spectrum()
    sim.nominal_input()
    sim.saturate()
    sim.cbf()
    u, omega = sim.u.copy(), sim.omega.copy()
    sim.record()
    sim.integrate()

    n, edges, R = 7, g.edges, p0.shape[0]
    cam = SEN.Camera(120.0, 5.0)
    a, b = QP.formation_terms(ph0, sim.p_des, edges, P.gamma)
    beta, d = B.bearings(p0, edges)
    Wk = np.zeros((R, len(edges)))
    u_ref, om_ref = np.zeros_like(u), np.zeros_like(omega)
    c = np.zeros_like(u)
    if method == "as":
        w, V = GR.spectrum(GR.assemble(W0, edges, n), n)
        wts, size = GR.cluster_weights(w, P.tie_tol)
        kc = int(size.max())
        Vc = V[..., :kc].reshape(R, n, 3, kc)
    for r in range(R):
        for i in range(n):
            nb, ks, sg = _neighbours(edges, i)
            b_i = beta[r, ks] * sg[:, None]                     # beta_ij
            w_ij, w_ji = SEN.directed_weights_i(b_i, d[r, ks], psi0[r, i], psi0[r, nb], cam)
            Wk[r, ks] = 0.5 * (w_ij + w_ji)
            if method == "as":
                d_hat = np.linalg.norm(ph0[r, nb] - ph0[r, i], axis=-1)
                gi, hi, si = SEN.gradient_i(Vc[r, i][None] - Vc[r, nb], b_i, d_hat, psi0[r, i], psi0[r, nb],
                                            cam, P.d_min, weights=wts[r, :kc])
                c[r, i] = AS.direction(gi, si, P.grad_eps)
                om_ref[r, i] = SEN.heading_command(hi, P.k_psi, P.yaw_rate_max)
            if method == "clf" or yaw_law == "centroid":
                om_ref[r, i] = SEN.centroid_yaw_rate_i(ph0[r, i], ph0[r, nb], psi0[r, i], P.k_psi, P.yaw_rate_max)
    u_ref = QP.as_input(a, b, c, P.k, P.eta)[0] if method == "as" else QP.clf_input(a, b)
    np.testing.assert_allclose(u, u_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(omega, om_ref, rtol=1e-9, atol=1e-12)
    assert 0.0 < Wk.min() < 1.0 or np.any(Wk == 0.0)            # the camera does cut information
    assert np.any(np.abs(om_ref) > 1e-6)                        # and the headings do turn
    Pi = B.projectors(beta)
    z = B.edge_vectors(ph0, edges)
    Pz = Wk[..., None] * np.einsum("rkxy,rky->rkx", Pi, z)
    E = B.incidence(n, edges)
    np.testing.assert_allclose(sim.p_hat, ph0 + P.dt * (u - P.k_e * np.matmul(E, Pz)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sim.W, (1 - P.rho * P.dt) * W0 + P.dt * Wk[..., None, None] * Pi, atol=1e-12)
    np.testing.assert_allclose(sim.p, p0 + P.dt * u, atol=1e-12)
    np.testing.assert_allclose(sim.psi, SEN.wrap_angle(psi0 + P.dt * om_ref), atol=1e-12)


def test_initial_headings_aim_at_the_estimated_neighbours_centroid():
    """At the initial estimates, as World and the agent nodes do, so that every backend starts alike."""
    g = make_graph("cycle", 7)
    sim = batch(g, Params(duration=1.0, fov=120.0), "clf")
    t = sim.p_hat[:, 1] + sim.p_hat[:, 6] - 2 * sim.p_hat[:, 0]  # drone 0's neighbours: 1 and 6
    np.testing.assert_allclose(sim.psi[:, 0], np.arctan2(t[:, 1], t[:, 0]), atol=1e-12)
    zero = batch(g, Params(duration=1.0, fov=120.0, initial_heading="zero"), "clf")
    np.testing.assert_array_equal(zero.psi, 0.0)


@pytest.mark.parametrize("method", ["as", "clf"])
def test_headings_respect_the_yaw_rate_limit(method):
    g = make_graph("rbr", 7)
    lim = 0.3
    P = Params(duration=4.0, fov=90.0, yaw_rate_max=lim, k_psi=5.0, initial_heading="zero")
    sim = batch(g, P, method)
    steps = []
    for _ in range(sim.steps):
        before = sim.psi.copy()
        sim.step()
        steps.append(np.abs(SEN.wrap_angle(sim.psi - before)))
    steps = np.array(steps)
    assert steps.max() <= lim * P.dt * (1 + 1e-12)
    assert steps.max() >= lim * P.dt * (1 - 1e-9)               # the limit is reached: the test can fail
    assert np.all(np.abs(sim.psi) <= np.pi)


@pytest.mark.parametrize("method", ["as", "clf"])
def test_drones_that_see_nothing_dead_reckon(method):
    """R_s below every spacing: no weight, so p_hat' = u and the estimation error p_hat - p never changes;
    the Gramian only forgets, lambda4 = g0-part exp(-rho t); the run finishes with finite results."""
    g = make_graph("cycle", 7)
    P = Params(duration=3.0, sensing_range=0.2)
    res = simulate(g, P, [0, 1], method, record_every=10, compiled=False)
    sim = batch(g, P, method, seeds=(0, 1))
    e0 = sim.p_hat - sim.p
    np.testing.assert_allclose(res["p_hat_final"] - res["p_final"], e0, atol=1e-12)
    np.testing.assert_array_equal(res["sensing_edges"], 0.0)
    np.testing.assert_array_equal(res["rigid_fraction"], 0.0)
    lam0 = res["lambda4"][:, 0]
    np.testing.assert_allclose(res["lambda4"][:, -1], lam0 * (1 - P.rho * P.dt) ** sim.steps, rtol=1e-9)
    for key, val in res.items():
        assert np.all(np.isfinite(val)), key


def test_one_blind_drone_keeps_its_own_motion():
    """Drone 0's camera looks away from both neighbours and never turns (k_psi = 0); its neighbours look at
    it. The run completes, drone 0's own weights stay 0 and the shared edges carry half their information."""
    g = make_graph("cycle", 7)
    p0 = batch(g, Params(duration=1.0), "clf", seeds=(3,)).p[0]
    t = p0[1] + p0[6] - 2 * p0[0]
    head = SEN.initial_headings("centroid", p0[None], g.edges)[0]
    head[0] = np.arctan2(t[1], t[0]) + np.pi                      # drone 0 looks away from its neighbours
    P = Params(duration=2.0, fov=60.0, k_psi=0.0, initial_heading=",".join(f"{x:.17g}" for x in head))
    sim = batch(g, P, "as", seeds=(3,))
    for _ in range(sim.steps):
        sim.step()
        k0 = [0, 6]                                              # edges (0, 1) and (0, 6)
        assert np.all(sim.w_ij[0, k0] == 0.0)
    res = sim.finish()
    assert np.all(np.isfinite(res["p_hat_final"])) and np.all(np.isfinite(res["lambda4"]))
    np.testing.assert_array_equal(sim.psi, np.broadcast_to(SEN.wrap_angle(head), sim.psi.shape))


def test_loss_of_rigidity_is_reported():
    """rbr with a 90 deg camera and 5 m range: the sensing framework is not always rigid. rigid_fraction is
    the mean of the 0/1 series over the recorded times, and each record is the rank test at that time."""
    g = make_graph("rbr", 7)
    P = Params(duration=10.0, fov=90.0, sensing_range=5.0)
    sim = batch(g, P, "clf", seeds=(0, 1, 2, 3))
    for _ in range(sim.steps):
        sim.step()
    res = sim.finish()
    assert set(np.unique(res["sensing_rigid"])) <= {0.0, 1.0}
    np.testing.assert_allclose(res["rigid_fraction"], res["sensing_rigid"].mean(axis=1))
    np.testing.assert_allclose(res["sensing_edges_mean"], res["sensing_edges"].mean(axis=1))
    assert np.all(res["sensing_edges"] <= g.m) and np.all(res["sensing_edges"] >= 0)
    assert np.any(res["rigid_fraction"] < 1.0)


def test_record_is_the_rank_test_at_the_true_positions():
    g = make_graph("rbr", 7)
    P = Params(duration=1.0, fov=90.0, sensing_range=5.0)
    sim = batch(g, P, "as", seeds=(0, 1, 2, 3))
    sim.measure()
    rigid, count = SEN.sensing_rigidity(sim.p, g.edges, *SEN.directed_weights(sim.beta, sim.d, sim.psi, g.edges,
                                                                              SEN.Camera(90.0, 5.0)))
    sim.rates()
    sim.spectrum()
    sim.nominal_input()
    sim.saturate()
    sim.cbf()
    sim.record()
    np.testing.assert_array_equal(sim.rec["sensing_rigid"][:, 0], rigid)
    np.testing.assert_array_equal(sim.rec["sensing_edges"][:, 0], count)
    assert np.any(count < g.m)


def test_mixed_graph_batch_equals_separate_batches():
    """Runs of different graphs in one batch (union of edges, mask) match their own batches: an absent edge
    has no weight, counts as no sensing edge and does not steer the initial headings. Over 0.5 s: the
    limited camera's AS law amplifies round-off (the batches' eigh differ in the last bits; here from 1e-15
    to 1e-10 within 1.4 s), as the unlimited one does over longer horizons (docs/performance.md)."""
    P = Params(duration=0.5, fov=120.0, sensing_range=5.0)
    jobs = [(make_graph(g, 7), m, [0, 1]) for g in ("cycle", "rbr") for m in ("as", "clf")]
    together = simulate_many(jobs, P, record_every=10, exact=True, compiled=False)
    for job, res in zip(jobs, together):
        alone = simulate_many([job], P, record_every=10, exact=True, compiled=False)[0]
        for key in ("p_final", "p_hat_final", "psi_final", "lambda4", "sensing_edges", "rigid_fraction"):
            np.testing.assert_allclose(res[key], alone[key], rtol=1e-9, atol=1e-9, err_msg=key)


def test_mixed_sensor_batch_equals_separate_batches():
    """Jobs with their own cameras (a sensor sweep in one batch: per-run Camera fields) match a batch of each
    camera alone, set through the params; an unlimited camera mixed with limited ones goes through the
    sensing path, which reproduces the unlimited law. Same horizon and tolerance as the mixed-graph test."""
    base = Params(duration=0.5)
    sensors = [(120.0, 5.0), (90.0, 0.0), (360.0, 3.0), (360.0, 0.0)]
    jobs = [(make_graph(g, 7), m, [0, 1], s) for s in sensors for g in ("cycle", "rbr") for m in ("as", "clf")]
    together = simulate_many(jobs, base, record_every=10, exact=True, compiled=False)
    for (g, m, seeds, (fov, rs)), res in zip(jobs, together):
        own = Params(duration=0.5, fov=fov, sensing_range=rs)
        alone = simulate_many([(g, m, seeds)], own, record_every=10, exact=True, compiled=False,
                              sensing=True)[0]
        for key in ("p_final", "p_hat_final", "psi_final", "lambda4", "sensing_edges", "rigid_fraction"):
            np.testing.assert_allclose(res[key], alone[key], rtol=1e-9, atol=1e-9, err_msg=key)
    limited = [r["sensing_edges_mean"].mean() for r, j in zip(together, jobs) if j[3] == (90.0, 0.0)]
    assert min(limited) < max(r["sensing_edges_mean"].mean() for r in together)   # the cameras did differ


def test_a_job_camera_is_checked():
    with pytest.raises(ParamError, match="fov"):
        simulate_many([(make_graph("cycle", 7), "as", [0], (0.0, 5.0))], Params(duration=0.1))
