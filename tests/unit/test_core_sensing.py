"""Limited field of view and range (core/sensing.py). Independent checks: the weights re-derived here in plain
Python math from their definition, central finite differences of every derivative (activations, weights, the
information rate v^T G' v with G and v held fixed, and its tie average over a tie that is not of the Kronecker
form of G(0)), exact reduction to today's blocks and gradient at F = 360, R_s = 0, per-drone forms against
batched forms, and the rank test on frameworks whose rigidity is known."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import active_sensing as AS, bearings as B, gramian as Gr, graphs, sensing as S
from bearing_as_agent.core.params import ParamError, Params


# --- an independent transcription of the model -------------------------------------------------------------

def ramp_ref(x, lo, hi):
    if x <= lo:
        return 0.0
    if x >= hi:
        return 1.0
    return 0.5 * (1.0 - math.cos(math.pi * (x - lo) / (hi - lo)))


def weight_ref(b, d, psi, fov, rng_s, delta=10.0):
    """w = sigma_r(d) sigma_f(a(psi) . b) straight from the definitions."""
    sr = 1.0 if rng_s == 0 else 1.0 - ramp_ref(d, 0.8 * rng_s, rng_s)
    if fov >= 360:
        sf = 1.0
    else:
        c = math.cos(psi) * b[0] + math.sin(psi) * b[1]
        half = math.radians(fov / 2)
        sf = ramp_ref(c, math.cos(half), math.cos(max(half - math.radians(delta), 0.0)))
    return sr * sf


def info_rate_ref(p, psi, vs, wts, edges, fov, rng_s, Wg=None, rho=0.04):
    """lambda4' = v^T G' v (averaged over the vectors vs with weights wts), G' = -rho G + L_w(p, psi) assembled
    block by block with Kronecker products; G = assemble(Wg) held fixed."""
    n = p.shape[0]
    L = np.zeros((3 * n, 3 * n))
    for i, j in edges:
        rel = p[j] - p[i]
        d = np.linalg.norm(rel)
        b = rel / d
        Wk = 0.5 * (weight_ref(b, d, psi[i], fov, rng_s) + weight_ref(-b, d, psi[j], fov, rng_s))
        e = np.zeros(n)
        e[i], e[j] = -1, 1
        L += np.kron(np.outer(e, e), Wk * (np.eye(3) - np.outer(b, b)))
    Gdot = L if Wg is None else L - rho * Gr.assemble(Wg, edges, n)
    return sum(a * v.reshape(-1) @ Gdot @ v.reshape(-1) for v, a in zip(vs, wts))


def fd(f, x, h=1e-6):
    """Central differences of the scalar f at every entry of x."""
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        dx = np.zeros_like(x)
        dx[idx] = h
        g[idx] = (f(x + dx) - f(x - dx)) / (2 * h)
    return g


def scene(rng, n=6, spread=2.0, camera=None, zspread=0.3):
    """Flat-ish positions; each camera is turned so that one other drone sits in the middle of its FoV ramp
    (3D angle F/2 - delta/2 off the axis, +-0.03 rad), so that the ramps are reached whatever F."""
    fov = 120.0 if camera is None else camera.fov
    p = np.concatenate([rng.uniform(0, spread, (n, 2)), rng.uniform(0, zspread, (n, 1))], axis=1)
    tgt = (np.arange(n) + rng.integers(1, n, n)) % n
    rel = p[tgt] - p
    cos_el = np.hypot(rel[:, 0], rel[:, 1]) / np.linalg.norm(rel, axis=1)
    c_mid = math.cos(math.radians(min(fov, 359.0) / 2 - 5.0))
    az = np.arccos(np.clip(c_mid / cos_el, -1.0, 1.0)) * rng.choice([-1.0, 1.0], n)
    psi = np.arctan2(rel[:, 1], rel[:, 0]) + az + rng.uniform(-0.03, 0.03, n)
    return p, psi


# --- activations -------------------------------------------------------------------------------------------

def test_ramp_values_and_derivative():
    lo, hi = 0.3, 1.1
    for x in [-1.0, lo, 0.5, 0.7, 0.9, hi, 2.0]:
        s, ds = S.ramp(np.array(x), lo, hi)
        assert s == pytest.approx(ramp_ref(x, lo, hi), abs=1e-15)
        num = (ramp_ref(x + 1e-7, lo, hi) - ramp_ref(x - 1e-7, lo, hi)) / 2e-7
        assert ds == pytest.approx(num, abs=1e-6)
    assert S.ramp(np.array(0.7), lo, hi)[0] == pytest.approx(0.5, abs=1e-15)
    assert S.ramp(np.array(lo), lo, hi)[0] == 0.0 and S.ramp(np.array(hi), lo, hi)[0] == 1.0


@pytest.mark.parametrize("edge", ["lo", "hi"])
def test_ramp_is_c1_at_band_edges(edge):
    lo, hi = -0.2, 0.4
    x0 = lo if edge == "lo" else hi
    for h in (1e-3, 1e-4):
        # value continuous, slope tends to 0 from both sides (one-sided differences are O(h))
        left = (S.ramp(np.array(x0), lo, hi)[0] - S.ramp(np.array(x0 - h), lo, hi)[0]) / h
        right = (S.ramp(np.array(x0 + h), lo, hi)[0] - S.ramp(np.array(x0), lo, hi)[0]) / h
        assert abs(left) < 5 * h / (hi - lo) ** 2 and abs(right) < 5 * h / (hi - lo) ** 2
        assert abs(S.ramp(np.array(x0 + h), lo, hi)[1]) < 5 * h / (hi - lo) ** 2
        assert abs(S.ramp(np.array(x0 - h), lo, hi)[1]) < 5 * h / (hi - lo) ** 2
    assert S.ramp(np.array(x0), lo, hi)[1] == 0.0


def test_range_activation():
    R = 3.0
    d = np.linspace(0.1, 4.0, 41)          # off the kinks 2.4 and 3.0 (the C1 test checks those)
    s, ds = S.range_activation(d, R)
    np.testing.assert_allclose(s, [1.0 - ramp_ref(x, 0.8 * R, R) for x in d], atol=1e-15)
    np.testing.assert_allclose(ds, fd(lambda y: S.range_activation(y, R)[0].sum(), d), atol=1e-7)
    assert S.range_activation(np.array(2.4), R)[0] == 1.0 and S.range_activation(np.array(3.0), R)[0] == 0.0
    s0, ds0 = S.range_activation(np.array([0.0, 1.0, 1e6]), 0.0)
    assert np.all(s0 == 1.0) and np.all(ds0 == 0.0)


@pytest.mark.parametrize("fov", [5.0, 20.0, 60.0, 120.0, 200.0, 350.0])
def test_fov_activation(fov):
    lo, hi = S.fov_band(fov, 10.0)
    # the band stays inside [-1, 1] and is ordered: narrow cameras clamp F/2 - delta at 0
    assert -1.0 <= lo < hi <= 1.0
    assert hi == pytest.approx(math.cos(math.radians(max(fov / 2 - 10.0, 0.0))), abs=1e-15)
    c = np.linspace(-1.0, 1.0, 401)
    s, ds = S.fov_activation(c, fov, 10.0)
    assert np.all((s >= 0.0) & (s <= 1.0)) and np.all(np.diff(s) >= 0.0)
    assert S.fov_activation(np.array(1.0), fov, 10.0)[0] == 1.0       # on the axis: fully seen
    assert S.fov_activation(np.array(lo), fov, 10.0)[0] == 0.0
    inner = c[(c > -1 + 1e-6) & (c < 1 - 1e-6)]
    num = fd(lambda y: S.fov_activation(y, fov, 10.0)[0].sum(), inner, h=1e-7)
    np.testing.assert_allclose(S.fov_activation(inner, fov, 10.0)[1], num, atol=2e-5 * max(1.0, np.abs(num).max()))


def test_omnidirectional_camera_sees_straight_behind():
    s, ds = S.fov_activation(np.array([-1.0, 0.0, 1.0]), 360.0, 10.0)
    assert np.all(s == 1.0) and np.all(ds == 0.0)
    assert S.fov_band(360.0, 10.0) is None
    # a 359 deg camera still cuts a small cone behind (why F = 360 is a separate case)
    assert S.fov_activation(np.array(-1.0), 359.0, 10.0)[0] == 0.0


def test_camera_axis():
    psi = np.array([0.0, 0.4, -2.0])
    a, ap = S.camera_axis(psi), S.camera_axis_perp(psi)
    np.testing.assert_allclose(fd(lambda x: S.camera_axis(x).sum(axis=0) @ np.array([1.0, 2.0, 3.0]), psi),
                               ap @ np.array([1.0, 2.0, 3.0]), atol=1e-8)
    np.testing.assert_allclose(np.einsum("kx,kx->k", a, ap), 0.0, atol=1e-15)
    np.testing.assert_allclose(a[:, 2], 0.0)


# --- weights and their derivatives -------------------------------------------------------------------------

CAMERAS = [S.Camera(120.0, 3.0), S.Camera(20.0, 0.0), S.Camera(250.0, 2.5), S.Camera(360.0, 2.0)]


@pytest.mark.parametrize("cam", CAMERAS, ids=lambda c: f"F{c.fov:g}R{c.sensing_range:g}")
def test_directed_weights_match_definition(cam):
    rng = np.random.default_rng(1)
    g = graphs.complete(6)
    p, psi = scene(rng, 6, 3.0, cam)
    beta, d = B.bearings(p, g.edges)
    w_ij, w_ji = S.directed_weights(beta, d, psi, g.edges, cam)
    for k, (i, j) in enumerate(g.edges):
        assert w_ij[k] == pytest.approx(weight_ref(beta[k], d[k], psi[i], cam.fov, cam.sensing_range), abs=1e-14)
        assert w_ji[k] == pytest.approx(weight_ref(-beta[k], d[k], psi[j], cam.fov, cam.sensing_range), abs=1e-14)
    assert np.all((w_ij >= 0) & (w_ij <= 1))


@pytest.mark.parametrize("cam", CAMERAS[:3], ids=lambda c: f"F{c.fov:g}R{c.sensing_range:g}")
def test_weight_gradients_by_finite_differences(cam):
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(40):
        t, r = rng.uniform(-math.pi, math.pi), rng.uniform(1.0, 3.5)
        pi = rng.uniform(0, 3.0, 3)
        pj = pi + r * np.array([math.cos(t), math.sin(t), rng.uniform(-0.1, 0.1)])
        rel = pj - pi
        psi = t + rng.uniform(-1, 1) * math.radians(cam.fov / 2 + 5.0)
        b, d = rel / np.linalg.norm(rel), np.linalg.norm(rel)
        w, q, r = S.measurement_weight_grad(b, np.array(d), np.array(psi), cam)

        def w_of(p_i, p_j, ps):
            rr = p_j - p_i
            return weight_ref(rr / np.linalg.norm(rr), np.linalg.norm(rr), ps, cam.fov, cam.sensing_range)

        assert w == pytest.approx(w_of(pi, pj, psi), abs=1e-14)
        np.testing.assert_allclose(q, fd(lambda x: w_of(x, pj, psi), pi), atol=1e-6)
        np.testing.assert_allclose(-q, fd(lambda x: w_of(pi, x, psi), pj), atol=1e-6)
        assert r == pytest.approx((w_of(pi, pj, psi + 1e-6) - w_of(pi, pj, psi - 1e-6)) / 2e-6, abs=1e-6)
        checked += bool(np.abs(q).max() > 1e-3)
    assert checked >= 5        # the samples did reach the ramps


def test_weights_reduce_to_one_and_blocks_to_today():
    rng = np.random.default_rng(3)
    g = graphs.rbr(7)
    p = rng.uniform(0, 4, (2, 7, 3))
    psi = rng.uniform(-3, 3, (2, 7))
    beta, d = B.bearings(p, g.edges)
    cam = S.Camera()
    w_ij, w_ji = S.directed_weights(beta, d, psi, g.edges, cam)
    assert np.all(w_ij == 1.0) and np.all(w_ji == 1.0)
    blocks = S.weighted_blocks(beta, w_ij, w_ji)
    assert np.array_equal(blocks, B.projectors(beta))
    assert np.array_equal(S.weighted_blocks(beta, w_ij, w_ji, beta_ji=-beta), B.projectors(beta))


def test_weighted_blocks_with_each_ends_bearing():
    rng = np.random.default_rng(4)
    b1 = rng.standard_normal((5, 3))
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    b2 = -b1 + 0.05 * rng.standard_normal((5, 3))
    b2 /= np.linalg.norm(b2, axis=-1, keepdims=True)
    w1, w2 = rng.uniform(size=5), rng.uniform(size=5)
    got = S.weighted_blocks(b1, w1, w2, beta_ji=b2)
    for k in range(5):
        ref = 0.5 * (w1[k] * (np.eye(3) - np.outer(b1[k], b1[k])) + w2[k] * (np.eye(3) - np.outer(b2[k], b2[k])))
        np.testing.assert_allclose(got[k], ref, atol=1e-15)
    np.testing.assert_allclose(S.weighted_blocks(b1, w1, w2), 0.5 * (w1 + w2)[:, None, None] * B.projectors(b1),
                               atol=1e-15)


def test_directed_weights_per_drone_equal_batched():
    rng = np.random.default_rng(5)
    g = graphs.rbr(7)
    cam = S.Camera(120.0, 3.5)
    p, psi = scene(rng, 7, 3.0, cam)
    beta, d = B.bearings(p, g.edges)
    w_ij, w_ji = S.directed_weights(beta, d, psi, g.edges, cam)
    W = S.edge_weights(w_ij, w_ji)
    for i in range(7):
        nb = g.neighbors[i]
        bij, dij = B.neighbor_bearings(p[i], p[nb])
        wi, wj = S.directed_weights_i(bij, dij, psi[i], psi[nb], cam)
        for kk, j in enumerate(nb):
            k = next(k for k, e in enumerate(g.edges) if set(e) == {i, j})
            own, other = (w_ij[k], w_ji[k]) if g.edges[k][0] == i else (w_ji[k], w_ij[k])
            assert wi[kk] == pytest.approx(own, abs=1e-15) and wj[kk] == pytest.approx(other, abs=1e-15)
            assert S.edge_weights(wi[kk], wj[kk]) == pytest.approx(W[k], abs=1e-15)


# --- the weighted active-sensing gradient ------------------------------------------------------------------

@pytest.mark.parametrize("cam", CAMERAS[:3], ids=lambda c: f"F{c.fov:g}R{c.sensing_range:g}")
def test_gradient_of_information_rate_by_finite_differences(cam):
    rng = np.random.default_rng(6)
    n = 6
    g = graphs.complete(n)
    Wg = Gr.initial_blocks(g.m, 0.5) + 0.1 * rng.uniform(size=(g.m, 1, 1)) * np.eye(3)
    reached = 0
    for _ in range(3):
        p, psi = scene(rng, n, 3.0, cam)
        v = rng.standard_normal((n, 3))
        v /= np.linalg.norm(v)
        beta, d = B.bearings(p, g.edges)
        grad, h, scale = S.gradient(v, beta, d, psi, g.edges, cam, d_min=1e-9)
        ref_p = fd(lambda x: info_rate_ref(x, psi, [v], [1.0], g.edges, cam.fov, cam.sensing_range, Wg), p)
        ref_h = fd(lambda x: info_rate_ref(p, x, [v], [1.0], g.edges, cam.fov, cam.sensing_range, Wg), psi)
        np.testing.assert_allclose(grad, ref_p, atol=1e-6 * np.abs(ref_p).max())
        np.testing.assert_allclose(h, ref_h, atol=1e-6 * max(np.abs(ref_h).max(), 1e-3))
        assert np.all(np.linalg.norm(grad, axis=-1) <= scale + 1e-12)
        # the weight-derivative terms matter: today's gradient weighted by W alone misses them
        W = S.edge_weights(*S.directed_weights(beta, d, psi, g.edges, cam))
        plain, _ = AS.gradient(v, beta, d, g.edges, 1e-9, edge_weight=W)
        reached += np.abs(plain - ref_p).max() > 1e-3 * np.abs(ref_p).max()
        assert np.abs(ref_h).max() > 1e-4
    assert reached >= 2


def test_information_rate_matches_definition():
    rng = np.random.default_rng(15)
    g = graphs.rbr(7)
    cam = S.Camera(120.0, 3.0)
    p, psi = scene(rng, 7, 3.0, cam)
    V = rng.standard_normal((7, 3, 2))
    got = S.information_rate(p, psi, V, g.edges, cam, weights=np.array([0.25, 0.75]))
    ref = info_rate_ref(p, psi, [V[..., 0], V[..., 1]], [0.25, 0.75], g.edges, cam.fov, cam.sensing_range)
    assert got == pytest.approx(ref, rel=1e-12)


def test_gradient_batched_over_runs_equals_each_run():
    rng = np.random.default_rng(7)
    g = graphs.rbr(7)
    cam = S.Camera(140.0, 3.0)
    p = rng.uniform(0, 3.0, (2, 3, 7, 3))
    psi = rng.uniform(-3, 3, (2, 3, 7))
    V = rng.standard_normal((2, 3, 7, 3, 4))
    wts = rng.uniform(size=(2, 3, 4))
    mask = (rng.uniform(size=(2, 3, g.m)) > 0.2).astype(float)
    beta, d = B.bearings(p, g.edges)
    out = S.gradient(V, beta, d, psi, g.edges, cam, 0.1, weights=wts, edge_mask=mask)
    for a in range(2):
        for c in range(3):
            keep = mask[a, c] > 0
            one = S.gradient(V[a, c], beta[a, c][keep], d[a, c][keep], psi[a, c], g.edges[keep], cam, 0.1,
                             weights=wts[a, c])
            for x, y in zip(out, one):
                np.testing.assert_allclose(x[a, c], y, atol=1e-12)


def test_reduces_exactly_to_todays_gradient():
    rng = np.random.default_rng(8)
    g = graphs.rbr(7)
    p = rng.uniform(0, 4, (3, 7, 3))
    psi = rng.uniform(-3, 3, (3, 7))
    beta, d = B.bearings(p, g.edges)
    d_hat = d + 0.3 * rng.uniform(-1, 1, d.shape)
    V = rng.standard_normal((3, 7, 3, 3))
    wts = np.array([[1, 0, 0], [0.5, 0.5, 0], [1 / 3, 1 / 3, 1 / 3]])
    for cam in (S.Camera(), S.Camera(360.0, 0.0, 25.0)):
        grad, h, scale = S.gradient(V, beta, d_hat, psi, g.edges, cam, 0.1, weights=wts)
        ref, ref_scale = AS.gradient(V, beta, d_hat, g.edges, 0.1, weights=wts)
        np.testing.assert_allclose(grad, ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(scale, ref_scale, rtol=0, atol=1e-12)
        assert np.all(h == 0.0)
        g1, h1, s1 = S.gradient(V[..., 0], beta, d_hat, psi, g.edges, cam, 0.1)
        r1, rs1 = AS.gradient(V[..., 0], beta, d_hat, g.edges, 0.1)
        np.testing.assert_allclose(g1, r1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s1, rs1, rtol=0, atol=1e-12)


def tied_gramian(rng, n=6, mult=2):
    """A matrix-weighted Laplacian with a `mult`-fold tied lambda4 that is not of Kronecker form: random PSD
    edge blocks, then the lowest `mult` complement eigenvalues set equal (same eigenvectors)."""
    g = graphs.complete(n)
    A = rng.standard_normal((g.m, 3, 3))
    W = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(3)
    w, V = Gr.spectrum(Gr.assemble(W, g.edges, n))
    w2 = w.copy()
    w2[:mult] = w[0]
    Gt = V @ np.diag(w2) @ V.T
    return (Gt + Gt.T) / 2


def test_tie_average_by_finite_differences_and_basis_independence():
    rng = np.random.default_rng(9)
    n = 6
    cam = S.Camera(150.0, 3.0)
    edges = graphs.complete(n).edges
    Gt = tied_gramian(rng, n, 2)
    w, V = Gr.spectrum(Gt)
    assert w[1] - w[0] < 1e-12 * w[0] and w[2] - w[0] > 1e-2 * w[0]      # a genuine 2-fold tie
    weights, size = Gr.cluster_weights(w, 1e-3)
    assert size == 2
    p, psi = scene(rng, n, 3.0, cam)
    beta, d = B.bearings(p, edges)
    grad, h, _ = S.gradient(V.reshape(n, 3, -1), beta, d, psi, edges, cam, 1e-9, weights=weights)
    # rotate inside the tied eigenspace: the average must not change
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    V2 = V.copy()
    V2[:, :2] = V[:, :2] @ R
    np.testing.assert_allclose(Gt @ V2[:, :2], w[0] * V2[:, :2], atol=1e-10)
    grad2, h2, _ = S.gradient(V2.reshape(n, 3, -1), beta, d, psi, edges, cam, 1e-9, weights=weights)
    np.testing.assert_allclose(grad2, grad, atol=1e-12)
    np.testing.assert_allclose(h2, h, atol=1e-12)
    ga, ha, _ = S.gradient(V[:, 0].reshape(n, 3), beta, d, psi, edges, cam, 1e-9)
    gb, hb, _ = S.gradient(V2[:, 0].reshape(n, 3), beta, d, psi, edges, cam, 1e-9)
    assert np.abs(ga - gb).max() > 1e-3 * np.abs(ga).max() and np.abs(ha - hb).max() > 1e-3 * np.abs(ha).max()
    # independent: central differences of the averaged information rate
    vs = [V2[:, 0].reshape(n, 3), V2[:, 1].reshape(n, 3)]
    ref_p = fd(lambda x: info_rate_ref(x, psi, vs, [0.5, 0.5], edges, cam.fov, cam.sensing_range), p)
    ref_h = fd(lambda x: info_rate_ref(p, x, vs, [0.5, 0.5], edges, cam.fov, cam.sensing_range), psi)
    np.testing.assert_allclose(grad, ref_p, atol=1e-6 * np.abs(ref_p).max())
    np.testing.assert_allclose(h, ref_h, atol=1e-6 * np.abs(ref_h).max())


def test_kronecker_tie_of_G0_keeps_only_the_weight_terms():
    """At G(0) the projector term averages to 0 (docs/method.md); the weight terms do not: s_k > 0."""
    rng = np.random.default_rng(10)
    g = graphs.rbr(7)
    w, V = Gr.spectrum(Gr.assemble(Gr.initial_blocks(g.m, 0.5), g.edges, 7))
    weights, size = Gr.cluster_weights(w, 1e-3)
    p, psi = scene(rng, 7, 3.0, S.Camera(120.0, 3.0))
    beta, d = B.bearings(p, g.edges)
    Vn = V.reshape(7, 3, -1)
    grad, h, scale = S.gradient(Vn, beta, d, psi, g.edges, S.Camera(120.0, 3.0), 1e-9, weights=weights)
    w_ij, w_ji = S.directed_weights(beta, d, psi, g.edges, S.Camera(120.0, 3.0))
    pi_term, _ = AS.gradient(Vn, beta, d, g.edges, 1e-9, weights=weights, edge_weight=S.edge_weights(w_ij, w_ji))
    assert np.abs(pi_term).max() < 1e-12 * scale.max()
    assert np.abs(grad).max() > 1e-3 and np.abs(h).max() > 1e-3


def test_gradient_per_drone_equals_batched():
    rng = np.random.default_rng(11)
    g = graphs.rbr(7)
    cam = S.Camera(120.0, 3.5)
    p, psi = scene(rng, 7, 3.0, cam)
    p_hat = p + 0.2 * rng.standard_normal(p.shape)
    beta, _ = B.bearings(p, g.edges)
    _, d_hat = B.bearings(p_hat, g.edges)
    V = rng.standard_normal((7, 3, 2))
    wts = np.array([0.5, 0.5])
    grad, h, scale = S.gradient(V, beta, d_hat, psi, g.edges, cam, 0.1, weights=wts)
    g1, h1, s1 = S.gradient(V[..., 0], beta, d_hat, psi, g.edges, cam, 0.1)
    for i in range(7):
        nb = g.neighbors[i]
        bij, _ = B.neighbor_bearings(p[i], p[nb])
        _, dij = B.neighbor_bearings(p_hat[i], p_hat[nb])
        gi, hi, si = S.gradient_i(V[i][None] - V[nb], bij, dij, psi[i], psi[nb], cam, 0.1, weights=wts)
        np.testing.assert_allclose(gi, grad[i], atol=1e-12)
        assert hi == pytest.approx(h[i], abs=1e-12) and si == pytest.approx(scale[i], abs=1e-12)
        gi, hi, si = S.gradient_i(V[i, :, 0][None] - V[nb, :, 0], bij, dij, psi[i], psi[nb], cam, 0.1)
        np.testing.assert_allclose(gi, g1[i], atol=1e-12)
        assert hi == pytest.approx(h1[i], abs=1e-12) and si == pytest.approx(s1[i], abs=1e-12)
    assert np.abs(h).max() > 1e-3


def test_heading_command():
    h = np.array([-5.0, -0.1, 0.0, 0.2, 3.0])
    np.testing.assert_allclose(S.heading_command(h, 2.0, 1.0), [-1.0, -0.2, 0.0, 0.4, 1.0])
    np.testing.assert_allclose(S.heading_command(h, 2.0, 0.0), 2.0 * h)      # 0 = no limit


# --- CLF-only yaw law --------------------------------------------------------------------------------------

def test_wrap_and_heading_step():
    x = np.array([0.0, math.pi, -math.pi, 3 * math.pi + 0.1, -7.0, 1e-3])
    wr = S.wrap_angle(x)
    assert np.all((wr > -math.pi) & (wr <= math.pi))
    np.testing.assert_allclose(np.cos(wr), np.cos(x), atol=1e-12)
    np.testing.assert_allclose(np.sin(wr), np.sin(x), atol=1e-12)
    np.testing.assert_allclose(S.heading_step(np.array([3.1]), np.array([1.0]), 0.1), [3.2 - 2 * math.pi])


def test_centroid_yaw_rate():
    # drone 0 at the origin, neighbours at (1, 1) and (1, -1) + z offsets: centroid straight ahead at psi = 0
    p_hat = np.array([[0.0, 0, 0], [1, 1, 5], [1, -1, -2], [4, 4, 0]])
    edges = np.array([[0, 1], [0, 2], [2, 3]])
    for psi0, expect in [(0.0, 0.0), (0.3, -0.3), (-0.2, 0.2), (3.0, -1.0)]:
        psi = np.array([psi0, 0.0, 0.0, 0.0])
        om = S.centroid_yaw_rate(p_hat, psi, edges, k_psi=1.0, yaw_rate_max=1.0)
        assert om[0] == pytest.approx(expect, abs=1e-12)
    # drone 2's neighbours 0 and 3: centroid (2, 2) - (1, -1) = (1, 3)
    om = S.centroid_yaw_rate(p_hat, np.zeros(4), edges, 0.5, 0.0)
    assert om[2] == pytest.approx(0.5 * math.atan2(3.0, 1.0), abs=1e-12)
    # a centroid straight above or below: no direction, no turn
    assert S.centroid_yaw_rate(np.array([[0.0, 0, 0], [0, 0, 1.0]]), np.array([0.4, 0.0]),
                               np.array([[0, 1]]), 1.0, 1.0)[0] == 0.0


def test_centroid_yaw_rate_per_drone_equals_batched():
    rng = np.random.default_rng(12)
    g = graphs.rbr(7)
    p_hat = rng.uniform(0, 4, (2, 7, 3))
    psi = rng.uniform(-3, 3, (2, 7))
    om = S.centroid_yaw_rate(p_hat, psi, g.edges, 0.8, 0.5)
    for r in range(2):
        for i in range(7):
            nb = g.neighbors[i]
            assert S.centroid_yaw_rate_i(p_hat[r, i], p_hat[r, nb], psi[r, i], 0.8, 0.5) == pytest.approx(
                om[r, i], abs=1e-12)
    assert np.abs(om).max() == pytest.approx(0.5)


def test_centroid_law_turns_the_camera_onto_its_neighbours():
    """Closed loop on fixed positions: after a few time constants every neighbour centroid is on the axis."""
    rng = np.random.default_rng(13)
    g = graphs.cycle(5)
    p = rng.uniform(0, 4, (5, 3))
    psi = rng.uniform(-3, 3, 5)
    for _ in range(2000):
        psi = S.heading_step(psi, S.centroid_yaw_rate(p, psi, g.edges, 1.0, 1.0), 0.01)
    assert np.abs(S.wrap_angle(psi - S.initial_headings("centroid", p, g.edges))).max() < 1e-6


def test_initial_headings():
    p = np.array([[0.0, 0, 0], [0, 2, 0], [-3, 0, 0]])
    edges = np.array([[0, 1], [1, 2]])
    np.testing.assert_allclose(S.initial_headings("centroid", p, edges),
                               [math.pi / 2, math.atan2(-2, -1.5), math.atan2(2, 3)], atol=1e-12)
    assert np.all(S.initial_headings("zero", p, edges) == 0.0)
    np.testing.assert_allclose(S.initial_headings((0.1, 0.2, 4.0), p, edges), [0.1, 0.2, 4.0 - 2 * math.pi])
    np.testing.assert_allclose(S.initial_headings("0.1, 0.2,-0.3", p, edges), [0.1, 0.2, -0.3])
    assert S.initial_headings("zero", np.zeros((4, 3, 3)), edges).shape == (4, 3)


# --- rank test ---------------------------------------------------------------------------------------------

def test_sensing_rigidity_known_frameworks():
    rng = np.random.default_rng(14)
    g = graphs.rbr(7)
    p = rng.standard_normal((7, 3))
    one = np.ones(g.m)
    assert S.sensing_rigidity(p, g.edges, one, one) == (True, g.m)
    # one direction suffices to keep an edge; rbr stays rigid with any one edge lost
    w_ij, w_ji = one.copy(), one.copy()
    w_ij[0] = 0.0
    w_ij[3], w_ji[3] = 0.0, 0.0
    assert S.sensing_rigidity(p, g.edges, w_ij, w_ji) == (True, g.m - 1)
    c = graphs.cycle(7)                                    # 14 < 3N - 4 = 17: never rigid
    assert S.sensing_rigidity(p, c.edges, np.ones(7), np.ones(7)) == (False, 7)
    tri = graphs.complete(3)
    assert S.sensing_rigidity(rng.standard_normal((3, 3)), tri.edges, np.ones(3), np.ones(3)) == (True, 3)
    line_pos = np.array([[0.0, 0, 0], [1, 1, 1], [3, 3, 3]])           # collinear: rank 4 < 5
    assert S.sensing_rigidity(line_pos, tri.edges, np.ones(3), np.ones(3)) == (False, 3)
    zero = np.zeros(g.m)
    assert S.sensing_rigidity(p, g.edges, zero, zero) == (False, 0)


def test_sensing_rigidity_batched_and_from_range():
    g = graphs.complete(4)
    base = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    p = np.stack([base, base * np.array([1, 1, 10.0])])              # run 1: drone 3 out of range of all
    beta, d = B.bearings(p, g.edges)
    w_ij, w_ji = S.directed_weights(beta, d, np.zeros((2, 4)), g.edges, S.Camera(360.0, 5.0))
    ibr, count = S.sensing_rigidity(p, g.edges, w_ij, w_ji)
    assert ibr.tolist() == [True, False] and count.tolist() == [6, 3]
    assert S.sensing_edges(w_ij, w_ji).sum(axis=-1).tolist() == [6, 3]


# --- parameters --------------------------------------------------------------------------------------------

def test_sensing_params_accept_defaults_and_lists():
    """The sensing model's parameters are Params' (checked where a Params is made)."""
    Params(fov=360.0, sensing_range=0.0, initial_heading="centroid")
    Params(n=3, fov=20.0, sensing_range=3.0, yaw_rate_max=0.0, k_psi=0.0, initial_heading="zero")
    Params(n=3, fov=120.0, sensing_range=3.0, initial_heading="0,1,2")
    Params(n=3, fov=120.0, sensing_range=3.0, initial_heading=(0.0, 1.0, 2.0))


@pytest.mark.parametrize("kw, word", [
    (dict(fov=0.0), "fov"), (dict(fov=361.0), "fov"), (dict(fov=float("nan")), "fov"),
    (dict(sensing_range=-1.0), "sensing_range"), (dict(sensing_range=float("inf")), "sensing_range"),
    (dict(yaw_rate_max=-0.1), "yaw_rate_max"), (dict(k_psi=-1.0), "k_psi"), (dict(k_psi=float("nan")), "k_psi"),
    (dict(initial_heading="0,1"), "initial_heading"), (dict(initial_heading=[0, 1, 2, 3]), "initial_heading"),
    (dict(initial_heading="0,nan,1"), "initial_heading"), (dict(initial_heading="north"), "initial_heading"),
    (dict(initial_heading=[0, float("inf"), 1]), "initial_heading"),
])
def test_sensing_params_refused_with_one_line(kw, word):
    with pytest.raises(ParamError) as err:
        Params(n=3, **{"fov": 90.0, "sensing_range": 1.0, **kw})
    msg = str(err.value)
    assert word in msg and "\n" not in msg and err.value.field == word


def test_a_camera_is_checked_where_it_is_made():
    for kw, word in ((dict(fov=400.0), "fov"), (dict(fov=0.0), "fov"), (dict(sensing_range=-1.0), "sensing_range")):
        with pytest.raises(ParamError) as err:
            S.Camera(**kw)
        assert err.value.field == word and "\n" not in str(err.value)
    assert not S.Camera().limited and S.Camera(120.0).limited and S.Camera(360.0, 2.0).limited


# --- one camera per run ------------------------------------------------------------------------------------

def test_per_run_cameras_equal_each_runs_own_camera():
    """A batch of runs with different cameras (Camera.per_run: (R, 1) fields, omnidirectional and unlimited
    ones included) gives every run exactly, bit for bit, what its own scalar camera gives: the weights, their
    derivatives and the weighted gradient with its heading part."""
    rng = np.random.default_rng(11)
    g = graphs.complete(6)
    cams = [S.Camera(120.0, 3.0), S.Camera(360.0, 0.0), S.Camera(90.0, 0.0), S.Camera(360.0, 2.5),
            S.Camera(20.0, 3.0), S.Camera(120.0, 3.0)]
    scenes = [scene(rng, 6, 3.0, c) for c in cams]
    p = np.stack([s[0] for s in scenes])
    psi = np.stack([s[1] for s in scenes])
    beta, d = B.bearings(p, g.edges)
    V = rng.normal(size=(len(cams), 6, 3, 2))
    wts = np.array([0.5, 0.5])
    many = S.Camera.per_run(cams)
    assert many.fov.shape == (len(cams), 1)
    w_many = S.directed_weights(beta, d, psi, g.edges, many)
    wg_many = S.measurement_weight_grad(beta, d, psi[:, g.edges[:, 0]], many)
    grad_many = S.gradient(V, beta, d, psi, g.edges, many, 1e-9, weights=np.broadcast_to(wts, (len(cams), 2)))
    for r, cam in enumerate(cams):
        w_one = S.directed_weights(beta[r], d[r], psi[r], g.edges, cam)
        for a, b in zip(w_many, w_one):
            np.testing.assert_array_equal(a[r], b)
        for a, b in zip(wg_many, S.measurement_weight_grad(beta[r], d[r], psi[r, g.edges[:, 0]], cam)):
            np.testing.assert_array_equal(a[r], b)
        for a, b in zip(grad_many, S.gradient(V[r], beta[r], d[r], psi[r], g.edges, cam, 1e-9, weights=wts)):
            np.testing.assert_allclose(a[r], b, rtol=0, atol=1e-15)
    assert np.all(w_many[0][1] == 1.0) and not np.all(w_many[0][0] == 1.0)   # omni, unlimited; limited
    assert many.rows(slice(2, 4)) == S.Camera.per_run(cams[2:4])


def test_per_run_cameras_come_from_scalar_cameras():
    with pytest.raises(ParamError, match="scalar camera"):
        S.Camera.per_run([S.Camera(120.0), S.Camera.per_run([S.Camera(90.0)])])
    with pytest.raises(ParamError, match="ramp width"):
        S.Camera.per_run([S.Camera(120.0), S.Camera(90.0, delta=5.0)])
