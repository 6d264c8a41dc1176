"""The simulator's compiled kernels (numba) against the numpy forms they replace: the CBF filter's first
stage against cbf_filter_reference, the eigen-tracker step against EigenTracker's numpy step, the sensing weights against core.sensing, the Gramian
input against its formula."""
import numpy as np
import pytest

from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import cbf
from bearing_as_agent.core import sensing as S
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core.graphs import make_graph
from bearing_as_sim.engines.kernels import jit as _numba
from bearing_as_sim.engines.kernels import cbf as cbf_kernel
from bearing_as_sim.engines.kernels import gramian as gramian_kernel
from bearing_as_sim.engines.kernels import sensing as sensing_kernel
from bearing_as_sim.engines.kernels import tracker as tracker_kernel
from bearing_as_sim.engines.tracker import EigenTracker

pytestmark = pytest.mark.skipif(not _numba.available(), reason="numba not available: not installed, or BEARING_AS_NUMBA=0 (the numpy forms run)")


@pytest.mark.parametrize("spread", [0.8, 1.2, 3.0])
def test_compiled_cbf_filter_equals_reference(spread):
    """Crowded batches where one, two and three constraints are active and some instances are infeasible."""
    rng = np.random.default_rng(31)
    p = rng.uniform(0, spread, (40, 7, 3))
    u_nom = 2.0 * rng.standard_normal((40, 7, 3))
    u, a, f = cbf_kernel.cbf_filter(u_nom, p, 0.3, 10.0, 2.0)
    ur, ar, fr = cbf.cbf_filter_reference(u_nom, p, 0.3, 10.0, 2.0)
    np.testing.assert_allclose(u, ur, atol=1e-12)
    assert (a == ar).all() and (f == fr).all() and a.any()
    if spread == 0.8:
        assert f.any()                          # the infeasible branch is exercised
    if spread == 3.0:
        assert not a.all()                      # and the untouched one


def _tracked_pair(name, seed, runs=12):
    """(Gd(t), Gd(t + dt)-like perturbation, last Ritz vectors and lambda4) on random Gramians."""
    g = make_graph(name, 7)
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((runs, len(g.edges), 3, 3))
    W = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(3)
    G0 = GR.assemble_deflated(W, g.edges, 7)
    beta = rng.standard_normal((runs, len(g.edges), 3))
    beta /= np.linalg.norm(beta, axis=-1, keepdims=True)
    W1 = 0.99 * W + 0.01 * (np.eye(3) - beta[..., :, None] * beta[..., None, :])
    w0, V0 = np.linalg.eigh(G0)
    return GR.assemble_deflated(W1, g.edges, 7), V0[..., :5].copy(), w0[:, 0].copy()


@pytest.mark.parametrize("name", ["line", "cycle", "rbr", "complete"])
def test_compiled_tracker_step_equals_numpy_step(name):
    G1, X, lam4 = _tracked_pair(name, 5)
    num, comp = EigenTracker(7, compiled=False), EigenTracker(7, compiled=True)
    for tr in (num, comp):
        tr.X, tr.theta4 = X.copy(), lam4.copy()
    wn, Vn = num._iterate(G1, X)
    wc, Vc = comp._iterate(G1, X)
    np.testing.assert_allclose(wc, wn, rtol=1e-10)
    # same Ritz vectors up to sign (compare the spanned projectors vector by vector)
    np.testing.assert_allclose(np.abs(np.einsum("rik,rik->rk", Vc, Vn)), 1.0, atol=1e-8)
    np.testing.assert_allclose(np.swapaxes(Vc, -1, -2) @ Vc, np.broadcast_to(np.eye(5), (12, 5, 5)), atol=1e-12)
    # and a Ritz pair is close to the exact one: one step from the old eigenvectors
    we = np.linalg.eigvalsh(G1)
    assert np.max(np.abs(wc[:, 0] - we[:, 0]) / we[:, 0]) < 1e-4


def test_compiled_tracker_handles_ties():
    """Exactly tied eigenvalues (a cycle's G(0) = g0 L (x) I3: lambda4 is six-fold): Jacobi returns the
    tied Ritz values and an orthonormal basis of the same subspace as the numpy step (eigh)."""
    g = make_graph("cycle", 7)
    W = np.broadcast_to(0.5 * np.eye(3), (1, len(g.edges), 3, 3)).copy()
    G = GR.assemble_deflated(W, g.edges, 7)
    w, V = np.linalg.eigh(G)
    rng = np.random.default_rng(2)
    X = np.linalg.qr(V[..., :5] + 1e-3 * rng.standard_normal(V[..., :5].shape))[0]
    wk, Vk, ok = tracker_kernel.iterate(G, X, 0.99 * w[:, 0])
    num = EigenTracker(7, compiled=False)
    num.theta4 = w[:, 0].copy()
    wn, Vn = num._iterate(G, X)
    assert ok.all()
    np.testing.assert_allclose(wk, wn, rtol=1e-12)
    np.testing.assert_allclose(wk[0], w[0, :5], rtol=1e-9)          # all five inside the six-fold tie
    np.testing.assert_allclose(Vk @ np.swapaxes(Vk, -1, -2), Vn @ np.swapaxes(Vn, -1, -2), atol=1e-12)
    np.testing.assert_allclose(np.swapaxes(Vk, -1, -2) @ Vk, np.eye(5)[None], atol=1e-12)


@pytest.mark.parametrize("name", ["line", "rbr"])
def test_simulator_compiled_equals_numpy_forms(name):
    """The whole simulator with the kernels and with compiled=False, 0.3 s with collisions avoided: equal up
    to round-off (1e-8; over long horizons the AS law's switching amplifies round-off, docs/performance.md, "Centralized simulator")."""
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.centralized import simulate
    P = Params(duration=0.3, dt=0.01, d_safe=0.7)       # a large safety distance: the filter acts
    g = make_graph(name, 7)
    a = simulate(g, P, [0, 1, 2], "as", record_every=5)
    b = simulate(g, P, [0, 1, 2], "as", record_every=5, compiled=False)
    assert a["cbf_active_fraction"].max() > 0
    for k in ("lambda4", "lambda5", "estimation_error", "formation_error", "max_speed"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-8, err_msg=k)


@pytest.mark.parametrize("cams", [[S.Camera(120.0, 3.0)], [S.Camera(20.0, 0.0)], [S.Camera()],
                                  [S.Camera(120.0, 3.0), S.Camera(360.0, 0.0), S.Camera(90.0, 0.0),
                                   S.Camera(360.0, 2.5)]],
                         ids=["F120R3", "F20", "omni", "per-run"])
def test_compiled_sensing_weights_equal_core(cams):
    """kernels.sensing against core.sensing: both directions' weights and derivatives on scenes whose
    measurements sit in the ramps, with one camera or one per run."""
    rng = np.random.default_rng(41)
    g = make_graph("complete", 7)
    R = 8
    p = rng.uniform(0, 3.5, (R, 7, 3)) * np.array([1.0, 1.0, 0.1])
    psi = rng.uniform(-np.pi, np.pi, (R, 7))
    beta, d = B.bearings(p, g.edges)
    cam = cams[0] if len(cams) == 1 else S.Camera.per_run([cams[r % len(cams)] for r in range(R)])
    ref = S.directed_weight_grads(beta, d, psi, g.edges, cam)
    got = sensing_kernel.directed_weight_grads(beta, d, psi, g.edges, cam)
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    for a, b in zip(sensing_kernel.directed_weights(beta, d, psi, g.edges, cam),
                    S.directed_weights(beta, d, psi, g.edges, cam)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    w = ref[0]
    if cams[0].fov < 360.0:   # the samples reach the ramps, and below them (and above, but for a 20 deg camera)
        assert np.any((w > 0) & (w < 1)) and np.any(w == 0) and (cams[0].fov < 30.0 or np.any(w == 1))
        assert np.abs(ref[1]).max() > 1e-3 and np.abs(ref[2]).max() > 1e-3
    # unbatched input keeps its shape
    one = sensing_kernel.directed_weight_grads(beta[0], d[0], psi[0], g.edges, cams[0])
    for a, b in zip(one, S.directed_weight_grads(beta[0], d[0], psi[0], g.edges, cams[0])):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shape, masked", [((1, 7), False), ((30, 12), False), ((30, 12), True)])
def test_compiled_gramian_input_is_the_formula_bit_for_bit(shape, masked):
    """dt (I3 - beta beta^T) ew: the compiled loop gives the numpy form's numbers exactly (signs of zeros
    too), for a single run, a batch, and a batch with a 0/1 edge mask given as a strided view."""
    rng = np.random.default_rng(3)
    beta = rng.standard_normal(shape + (3,))
    beta /= np.linalg.norm(beta, axis=-1, keepdims=True)
    ew = (rng.random((2 * shape[0], shape[1])) > 0.3).astype(float)[::2] if masked else None
    got = gramian_kernel.dt_pi(beta, 0.01, ew)
    ref = gramian_kernel.dt_pi_numpy(beta, 0.01, ew)
    assert got.shape == shape + (3, 3)
    assert np.array_equal(got, ref) and np.array_equal(np.signbit(got), np.signbit(ref))
    # and the formula itself: dt (I3 - b b^T), zero on absent edges
    mask = np.ones(shape) if ew is None else ew
    np.testing.assert_allclose(ref, 0.01 * (np.eye(3) - beta[..., :, None] * beta[..., None, :])
                               * mask[..., None, None], rtol=0, atol=1e-17)


@pytest.mark.parametrize("R, N", [(1, 7), (150, 7), (3, 20), (2, 112)])
def test_compiled_motion_metrics_equal_core_metrics(R, N):
    """Peak speed, smallest pairwise distance and the flown acceleration's max and mean per run: the compiled
    loops against an independent form (numpy norms) and against core.metrics, for a single run, a batch and
    large N."""
    from bearing_as_agent.core import metrics as MET
    from bearing_as_sim.engines.kernels import metrics as MK
    rng = np.random.default_rng(R * N)
    p, u, v = (rng.standard_normal((R, N, 3)) for _ in range(3))
    pairs = MET.pair_index(N)
    speed, dmin = MK.speed_and_separation(p, u, pairs)
    d = p[:, :, None, :] - p[:, None, :, :]
    dist = np.linalg.norm(d, axis=-1) + np.where(np.eye(N, dtype=bool), np.inf, 0.0)
    np.testing.assert_allclose(dmin, dist.min(axis=(-1, -2)), rtol=1e-15)
    np.testing.assert_allclose(speed, np.linalg.norm(u, axis=-1).max(axis=-1), rtol=1e-15)
    peak, mean = MK.difference_stats(u, v, 0.01)
    acc = MET.flown_acceleration(u, v, 0.01)
    np.testing.assert_allclose(peak, acc.max(axis=-1), rtol=1e-15)
    np.testing.assert_allclose(mean, acc.mean(axis=-1), rtol=1e-14)
    # and core.metrics' numbers bit for bit (the mean over more than 8 drones: numpy sums pairwise)
    plain = MK.speed_and_separation_numpy(p, u, pairs) + MK.difference_stats_numpy(u, v, 0.01)
    for name, a, b in zip(("speed", "dmin", "peak", "mean"), (speed, dmin, peak, mean), plain):
        if name == "mean" and N > 8:
            np.testing.assert_allclose(a, b, rtol=1e-14)
        else:
            assert np.array_equal(a, b), name


@pytest.mark.parametrize("R, name, masked", [(1, "cycle", False), (150, "rbr", True), (4, "complete", True)])
def test_compiled_edge_quantities_are_the_core_formulas_bit_for_bit(R, name, masked):
    """kernels/edges.py against the numpy forms (core.bearings, the einsums of core.qp_clf and core.observer):
    equal bit for bit, for a single run, a masked batch, and scales from 1e-3 to 1e3."""
    from bearing_as_agent.core import observer as OBS
    from bearing_as_sim.engines.kernels import edges as EK
    g = make_graph(name, 7)
    rng = np.random.default_rng(R)
    scale = 10.0 ** rng.uniform(-3, 3, (R, 1, 1))
    p = rng.standard_normal((R, 7, 3)) * scale
    p_hat = p + 0.3 * rng.standard_normal((R, 7, 3)) * scale
    z_task = rng.standard_normal((g.m, 3))
    fast = EK.measure(p, p_hat, g.edges, z_task)
    plain = EK.measure_numpy(p, p_hat, g.edges, z_task)
    for label, a, b in zip(("beta", "d", "z_hat", "z_err", "sq", "d_hat"), fast, plain):
        assert a.shape == b.shape and np.array_equal(a, b), label
    beta, d = B.bearings(p, g.edges)
    assert np.array_equal(fast[0], beta) and np.array_equal(fast[1], d)
    ew = rng.integers(0, 2, (R, g.m)).astype(float) if masked else None
    Pz = EK.project(fast[2], fast[0], ew)
    assert np.array_equal(Pz, EK.project_numpy(fast[2], fast[0], ew))
    assert np.array_equal(Pz, OBS.project_edges(fast[2], fast[0], ew))


def test_einsum_order_of_three_terms():
    """The order kernels/edges.py relies on: numpy's einsum over x, y, z sums (x x' + z z') + y y'."""
    from bearing_as_sim.engines.kernels import edges as EK
    rng = np.random.default_rng(5)
    a, b = rng.standard_normal((2, 100000, 3)) * 10.0 ** rng.uniform(-3, 3, (2, 100000, 1))
    ordered = (a[:, 0] * b[:, 0] + a[:, 2] * b[:, 2]) + a[:, 1] * b[:, 1]
    assert np.array_equal(EK.dot3_numpy(a, b), ordered)
    assert not np.array_equal(EK.dot3_numpy(a, b), (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2])


@pytest.mark.parametrize("R, N", [(1, 7), (150, 7), (3, 20)])
def test_compiled_as_input_is_the_core_law_bit_for_bit(R, N):
    """kernels/qp.py against core.qp_clf.as_input of core.active_sensing.direction: equal bit for bit, with
    gradients below the threshold (c = 0), zero gradients, and a batch where the constraint is inactive."""
    from bearing_as_agent.core import active_sensing as AS
    from bearing_as_agent.core import qp_clf as QP
    from bearing_as_sim.engines.kernels import qp as QK
    rng = np.random.default_rng(R + N)
    g = rng.standard_normal((R, N, 3)) * 10.0 ** rng.uniform(-6, 1, (R, N, 1))
    g[0, 0] = 0.0
    scale = np.abs(rng.standard_normal((R, N)))
    a = rng.standard_normal((R, N, 3))
    b = rng.uniform(-1.0, 1.0, (R, N))
    b[0] = 10.0                                    # S_num > 0 in the first run: lam > 0
    if R > 1:
        b[-1] = -5.0                               # S_num < 0 in the last run: lam = 0
    u, lam = QK.as_input(g, scale, a, b, 1e-3, 0.8, 0.3)
    ur, lr = QP.as_input(a, b, AS.direction(g, scale, 1e-3), 0.8, 0.3)
    assert np.array_equal(u, ur) and np.array_equal(lam, lr)
    assert (AS.direction(g, scale, 1e-3) == 0).all(axis=-1).any() and (lr > 0).any()
    assert R == 1 or (lr == 0).any()


def test_compiled_running_figures_equal_numpy_forms():
    """The engine's running figures updated in the kernels (kernels/metrics.py track_motion, accumulate_*;
    kernels/cbf.py count_steps) against their numpy forms, bit for bit."""
    from bearing_as_agent.core import metrics as MET
    from bearing_as_sim.engines.kernels import metrics as MK
    rng = np.random.default_rng(9)
    R, N = 40, 7
    pairs = MET.pair_index(N)
    fast = [np.full(R, 0.5), np.full(R, 0.8), np.zeros(R, dtype=np.int64), np.zeros(R), np.zeros(R), np.zeros(R)]
    plain = [x.copy() for x in fast]
    for step in range(6):
        p, u, v = (rng.standard_normal((R, N, 3)) for _ in range(3))
        s1 = MK.track_motion(p, u, pairs, 0.6, *fast[:3])
        s2 = MK.track_motion_numpy(p, u, pairs, 0.6, *plain[:3])
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(s1, s2))
        MK.accumulate_acceleration(u, v, 0.01, fast[3], fast[4])
        MK.accumulate_acceleration_numpy(u, v, 0.01, plain[3], plain[4])
        MK.accumulate_chatter(v, p, fast[5])
        MK.accumulate_chatter_numpy(v, p, plain[5])
    for a, b in zip(fast, plain):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    assert fast[2].any() and not fast[2].all()
    active, infeas = rng.random((R, N)) < 0.1, rng.random((R, N)) < 0.05
    c1 = [np.zeros(R), np.zeros(R, dtype=np.int64)]
    c2 = [np.zeros(R), np.zeros(R, dtype=np.int64)]
    cbf_kernel.count_steps(active, infeas, *c1)
    cbf_kernel.count_steps_numpy(active, infeas, *c2)
    assert all(np.array_equal(a, b) for a, b in zip(c1, c2)) and c1[1].max() > 0


@pytest.mark.parametrize("R, masked", [(1, False), (75, True)])
def test_compiled_gradient_edge_terms_are_core_bit_for_bit(R, masked):
    """kernels/qp.py edge_terms against core.active_sensing.edge_terms, distances below d_min included, and the
    gradient they give against core.active_sensing.gradient_cluster."""
    from bearing_as_agent.core import active_sensing as AS
    from bearing_as_sim.engines.kernels import qp as QK
    g = make_graph("rbr", 7)
    rng = np.random.default_rng(R)
    V = rng.standard_normal((R, 7, 3, 2))
    w = np.full((R, 2), 0.5)
    beta, _ = B.bearings(rng.standard_normal((R, 7, 3)), g.edges)
    d_hat = rng.uniform(0.0, 3.0, (R, g.m))
    ew = rng.integers(0, 2, (R, g.m)).astype(float) if masked else None
    Sb, trS, _ = AS.cluster_products(V, w, beta, g.edges)
    fast, plain = QK.edge_terms(Sb, trS, beta, d_hat, 0.5, ew), AS.edge_terms(Sb, trS, beta, d_hat, 0.5, ew)
    assert all(np.array_equal(a, b) for a, b in zip(fast, plain)) and (d_hat < 0.5).any()
    E = B.incidence(7, g.edges)
    ref = AS.gradient_cluster(V, w, beta, d_hat, g.edges, 7, 0.5, ew, E)
    assert all(np.array_equal(a, b) for a, b in zip(AS.gradient_from_edge_terms(*fast, E), ref))


@pytest.mark.parametrize("R, K", [(1, 1), (75, 1), (3, 2), (75, 2), (4, 3)])
def test_compiled_cluster_products_are_core_bit_for_bit(R, K):
    """kernels/qp.py cluster_products against core.active_sensing.cluster_products, sign of zero included (an
    edge whose drones have the same vector entries gives w_k^a = 0), with the engine's inputs: V lifted by the
    translation complement, weights a column slice of the tie weights; K = 3 takes the numpy form."""
    from bearing_as_agent.core import active_sensing as AS
    from bearing_as_sim.engines.kernels import qp as QK
    g = make_graph("rbr", 7)
    rng = np.random.default_rng(10 * R + K)
    Vd = rng.standard_normal((R, 18, 5))
    V = np.matmul(GR.translation_complement(7), Vd[..., :K]).reshape(R, 7, 3, K)
    V[:, g.edges[0, 1]] = V[:, g.edges[0, 0]]
    weights = np.full((R, 5), 1.0 / K)[:, :K]
    beta, _ = B.bearings(rng.standard_normal((R, 7, 3)), g.edges)
    fast, plain = QK.cluster_products(V, weights, beta, g.edges), AS.cluster_products(V, weights, beta, g.edges)
    for a, b in zip(fast, plain):
        assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


@pytest.mark.parametrize("lead", [(1,), (75,), (2, 3)])
def test_compiled_deflated_gramian_is_core_bit_for_bit(lead):
    """kernels/gramian.py assemble_deflated against core.gramian.assemble_deflated, on the batch's union of edges
    with masked (zero) blocks."""
    from bearing_as_sim.engines.centralized import union_edges
    edges, ew = union_edges([make_graph(name, 7) for name in ("line", "cycle", "rbr")])
    rng = np.random.default_rng(len(lead))
    W = rng.standard_normal(lead + (len(edges), 3, 3))
    W = (W + np.swapaxes(W, -1, -2)) * ew[0][:, None, None]
    fast, plain = gramian_kernel.assemble_deflated(W, edges, 7), GR.assemble_deflated(W, edges, 7)
    assert fast.shape == lead + (18, 18) and np.array_equal(fast, plain)


def test_compiled_tie_cluster_is_core_tie_mask():
    """kernels/gramian.py tie_cluster against core.gramian.tie_mask and its count, with exact ties, ties
    within tie_tol, lambda4 = 0 (the eps floor) and a negative lambda4."""
    rng = np.random.default_rng(4)
    w = np.sort(rng.uniform(0.0, 1.0, (200, 5)), axis=-1)
    w[:50, 1] = w[:50, 0]
    w[50:100, 1:3] = w[50:100, :1] * (1.0 + 5e-4)
    w[100:110] = 0.0
    w[110:120, 0] = -1e-3
    mask, size = gramian_kernel.tie_cluster(w, 1e-3)
    ref = GR.tie_mask(w, 1e-3)
    assert np.array_equal(mask, ref) and np.array_equal(size, ref.sum(axis=-1)) and size.dtype == np.int64
    assert size.max() == 5 and (size == 1).any() and (size == 3).any()
