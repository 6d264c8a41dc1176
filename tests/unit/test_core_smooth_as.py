"""The smooth AS law (docs/method.md, "Smooth active sensing"): the spectral surrogate's gradient against central
finite differences of the surrogate of eigh(G(p)), also at an exact double eigenvalue; the rate-bounded QP's
closed form against scipy's SLSQP and an independent KKT solve; the Params rules of the new fields."""
import numpy as np
import pytest
from scipy.optimize import minimize

from bearing_as_agent.core import bearings as B, gramian as GR, graphs, qp_clf, spectral_surrogate as SS
from bearing_as_agent.core.params import ParamError, Params

N = 7


def random_blocks(rng, m):
    """Per-edge blocks of a Gramian-like matrix: g0 I3 plus a random PSD part (not of the Kronecker form)."""
    A = rng.standard_normal((m, 3, 3))
    return 0.3 * np.eye(3) + 0.2 * np.einsum("kxa,kya->kxy", A, A)


class Problem:
    """Phi(p) = F(lowest K eigenvalues of Gd_fixed + tau Q^T L_beta(p) Q): the surrogate one Euler step of (9)
    ahead. Its exact gradient at p is tau sum_k pi_k grad_p (v_k^T L_beta(p) v_k), v_k held fixed, evaluated at
    the eigenpairs of the matrix at p itself -- what spectral_surrogate.gradient computes."""

    def __init__(self, name, seed, K, r, double=False, tau=0.4):
        rng = np.random.default_rng(seed)
        self.g = graphs.make_graph(name, N)
        self.K, self.r, self.tau = K, r, tau
        self.p = rng.uniform(0, 4, (N, 3))
        self.Gd = GR.assemble_deflated(random_blocks(rng, len(self.g.edges)), self.g.edges, N)
        if double:
            # move lambda_2 onto lambda_1 at p: an exact double eigenvalue inside the window
            w, V = np.linalg.eigh(self.matrix(self.p))
            self.Gd = self.Gd + (w[0] - w[1]) * np.outer(V[:, 1], V[:, 1])

    def matrix(self, p):
        beta, _ = B.bearings(p, self.g.edges)
        Pi = np.eye(3) - beta[:, :, None] * beta[:, None, :]
        return self.Gd + self.tau * GR.assemble_deflated(Pi, self.g.edges, N)

    def phi(self, p):
        return SS.surrogate(np.linalg.eigvalsh(self.matrix(p))[: self.K], self.r)

    def lambda1(self, p):
        return np.linalg.eigvalsh(self.matrix(p))[0]

    def gradient(self, p):
        lam, Vc = SS.lowest_pairs(self.matrix(p), self.K)
        V = (GR.translation_complement(N) @ Vc).reshape(N, 3, self.K)
        beta, d = B.bearings(p, self.g.edges)
        g, scale = SS.gradient(V, lam, beta, d, self.g.edges, N, d_min=1e-9, r=self.r)
        return self.tau * g, self.tau * scale


def fd(f, p, h):
    out = np.zeros_like(p)
    for i in range(p.shape[0]):
        for x in range(3):
            dp = np.zeros_like(p)
            dp[i, x] = h
            out[i, x] = (f(p + dp) - f(p - dp)) / (2 * h)
    return out


def test_weights_are_the_derivatives_of_the_power_mean():
    rng = np.random.default_rng(1)
    for r in (1.0, 4.0, 8.0, 20.0):
        lam = np.sort(rng.uniform(0.05, 2.0, 4))
        F, pi = SS.surrogate_weights(lam, r)
        np.testing.assert_allclose(F, np.sum(lam ** -r) ** (-1 / r), rtol=1e-13)
        h = 1e-6 * lam[0]
        ref = [(SS.surrogate(lam + h * e, r) - SS.surrogate(lam - h * e, r)) / (2 * h) for e in np.eye(4)]
        np.testing.assert_allclose(pi, ref, rtol=1e-6, atol=1e-8)   # FD round-off ~ 1e-16 F / h
        assert lam[0] * 4 ** (-1 / r) <= F <= lam[0]
    # scale-free: no overflow at the Gramian's small eigenvalues, equal weights at a K-fold tie
    F, pi = SS.surrogate_weights(np.full(3, 1e-30), 8.0)
    np.testing.assert_allclose(F, 1e-30 * 3 ** (-1 / 8), rtol=1e-13)
    np.testing.assert_allclose(pi, 3 ** (-9 / 8), rtol=1e-13)


@pytest.mark.parametrize("name,K,r", [("rbr", 3, 8.0), ("cycle", 3, 4.0), ("line", 1, 8.0), ("complete", 5, 2.0)])
def test_gradient_matches_finite_differences(name, K, r):
    prob = Problem(name, 3, K, r)
    w = np.linalg.eigvalsh(prob.matrix(prob.p))
    assert w[K] - w[K - 1] > 1e-3 * w[K]          # the window does not cut a tie
    g, scale = prob.gradient(prob.p)
    ref = fd(prob.phi, prob.p, 1e-6)
    np.testing.assert_allclose(g, ref, atol=1e-6 * np.abs(ref).max())
    assert np.all(np.linalg.norm(g, axis=-1) <= scale * (1 + 1e-12))


@pytest.mark.parametrize("name", ["rbr", "cycle"])
def test_gradient_at_an_exact_double_eigenvalue(name):
    prob = Problem(name, 5, 3, 8.0, double=True)
    w = np.linalg.eigvalsh(prob.matrix(prob.p))
    assert w[1] - w[0] < 1e-13 * w[0] and w[3] - w[2] > 1e-3 * w[3]
    g, _ = prob.gradient(prob.p)
    for h in (1e-5, 1e-6):                       # differentiable: the difference quotients converge to g
        ref = fd(prob.phi, prob.p, h)
        np.testing.assert_allclose(g, ref, atol=1e-5 * np.abs(ref).max())
    # a check that can fail: lambda4 alone has a kink there, its one-sided slopes differ
    i, x = np.unravel_index(np.argmax(np.abs(g)), g.shape)
    dp = np.zeros_like(prob.p)
    dp[i, x] = 1e-6
    up = (prob.lambda1(prob.p + dp) - prob.lambda1(prob.p)) / 1e-6
    down = (prob.lambda1(prob.p) - prob.lambda1(prob.p - dp)) / 1e-6
    assert abs(up - down) > 1e-3 * max(abs(up), abs(down))


def test_gradient_independent_of_the_basis_of_a_tie():
    prob = Problem("rbr", 6, 3, 8.0, double=True)
    lam, Vc = SS.lowest_pairs(prob.matrix(prob.p), 3)
    c, s = np.cos(0.7), np.sin(0.7)
    Vr = Vc.copy()
    Vr[:, 0], Vr[:, 1] = c * Vc[:, 0] + s * Vc[:, 1], -s * Vc[:, 0] + c * Vc[:, 1]
    beta, d = B.bearings(prob.p, prob.g.edges)
    Q = GR.translation_complement(N)
    g1, _ = SS.gradient((Q @ Vc).reshape(N, 3, 3), lam, beta, d, prob.g.edges, N, 1e-9, 8.0)
    g2, _ = SS.gradient((Q @ Vr).reshape(N, 3, 3), lam, beta, d, prob.g.edges, N, 1e-9, 8.0)
    np.testing.assert_allclose(g1, g2, atol=1e-12 * np.abs(g1).max())


def test_per_drone_gradient_equals_the_batched_one():
    prob = Problem("rbr", 7, 3, 8.0)
    lam, Vc = SS.lowest_pairs(prob.matrix(prob.p), 3)
    V = (GR.translation_complement(N) @ Vc).reshape(N, 3, 3)
    beta, d = B.bearings(prob.p, prob.g.edges)
    g, scale = SS.gradient(V, lam, beta, d, prob.g.edges, N, 0.1, 8.0)
    for i in range(N):
        nb = prob.g.neighbors[i]
        bij, dij = B.neighbor_bearings(prob.p[i], prob.p[nb])
        gi, si = SS.gradient_i(V[i][None] - V[nb], lam, bij, dij, 0.1, 8.0)
        np.testing.assert_allclose(gi, g[i], atol=1e-13)
        np.testing.assert_allclose(si, scale[i], atol=1e-13)


# ------------------------------------------------------------------------------ rate-bounded QP

def instance(rng, n=5, zero_c=False):
    g = graphs.cycle(n)
    a, b = qp_clf.formation_terms(rng.uniform(0, 3, (n, 3)), rng.uniform(0, 3, (n, 3)), g.edges, 1.0)
    c = rng.standard_normal((n, 3))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    if zero_c:
        c[rng.integers(n)] = 0.0
    return a, b, c, rng.standard_normal((n, 3))


def hessian(c, eta, mu):
    return c[:, None] * c[None, :] + eta * (np.eye(3) - c[:, None] * c[None, :]) + mu * np.eye(3)


def slsqp_rate(a, b, c, v, k, eta, mu):
    """min sum_i 1/2 u^T (c c^T + eta (I - c c^T)) u - k c^T u + 1/2 mu |u - v|^2 s.t. sum a^T u + b <= 0."""
    n = a.shape[0]

    def cost(x):
        u = x.reshape(n, 3)
        cu = np.sum(c * u, axis=1)
        perp = u - cu[:, None] * c
        return np.sum(0.5 * cu ** 2 + 0.5 * eta * np.sum(perp ** 2, 1) - k * cu + 0.5 * mu * np.sum((u - v) ** 2, 1))

    cons = [{"type": "ineq", "fun": lambda x: -(np.sum(a * x.reshape(n, 3)) + b.sum()), "jac": lambda x: -a.ravel()}]
    return minimize(cost, v.ravel(), constraints=cons, method="SLSQP", options={"ftol": 1e-15, "maxiter": 500}).x


def kkt_rate(a, b, c, v, k, eta, mu):
    """The same QP by a dense KKT solve with the constraint active, else the unconstrained optimum."""
    n = a.shape[0]
    H = np.zeros((3 * n, 3 * n))
    for i in range(n):
        H[3 * i:3 * i + 3, 3 * i:3 * i + 3] = hessian(c[i], eta, mu)
    q = (k * c + mu * v).ravel()
    u = np.linalg.solve(H, q)
    if a.ravel() @ u + b.sum() <= 0:
        return u, 0.0
    K = np.block([[H, a.reshape(-1, 1)], [a.reshape(1, -1), np.zeros((1, 1))]])
    sol = np.linalg.solve(K, np.concatenate([q, [-b.sum()]]))
    return sol[:-1], sol[-1]


@pytest.mark.parametrize("mu", [0.0, 0.5, 10.0])
def test_rate_qp_closed_form_vs_slsqp_and_kkt(mu):
    rng = np.random.default_rng(30)
    k, eta = 0.2, 0.01
    seen = {"active": 0, "inactive": 0}
    for trial in range(30):
        a, b, c, v = instance(rng, 5, zero_c=trial % 3 == 0)
        if trial % 2:   # a constraint the unconstrained optimum satisfies
            c = -a / np.linalg.norm(a, axis=1, keepdims=True)
            v = -0.3 * a
            b = 1e-3 * b
        u, lam = qp_clf.as_rate_input(a, b, c, v, k, eta, mu)
        u_kkt, lam_kkt = kkt_rate(a, b, c, v, k, eta, mu)
        np.testing.assert_allclose(u.ravel(), u_kkt, atol=1e-9 * max(1.0, np.abs(u_kkt).max()))
        np.testing.assert_allclose(lam, lam_kkt, atol=1e-9 * max(1.0, lam_kkt))
        ref = slsqp_rate(a, b, c, v, k, eta, mu)
        np.testing.assert_allclose(u.ravel(), ref, atol=5e-5 * max(1.0, np.abs(ref).max()))
        seen["active" if lam > 0 else "inactive"] += 1
    assert seen["active"] >= 5 and seen["inactive"] >= 5


def test_rate_qp_reduces_to_the_paper_and_to_its_pieces():
    rng = np.random.default_rng(31)
    a, b, c, v = instance(rng, 6)
    u0, lam0 = qp_clf.as_input(a, b, c, 0.2, 0.01)
    u, lam = qp_clf.as_rate_input(a, b, c, v, 0.2, 0.01, 0.0)
    np.testing.assert_allclose(u, u0, rtol=1e-12, atol=1e-15)   # mu = 0 is (28); the engine runs (28) itself
    np.testing.assert_allclose(lam, lam0, rtol=1e-12)
    # per-drone pieces and the consensus sums give the centralized input
    u, _ = qp_clf.as_rate_input(a, b, c, v, 0.2, 0.01, 10.0)
    Hq, Ha, num, den = qp_clf.as_rate_terms(a, b, c, v, 0.2, 0.01, 10.0)
    for i in range(6):
        np.testing.assert_allclose(qp_clf.as_rate_input_from_sums(Hq[i], Ha[i], num.sum(), den.sum(), 1e-12), u[i],
                                   atol=1e-12)
    # H^-1 by the closed form against a dense solve
    for i in range(6):
        np.testing.assert_allclose(qp_clf.hinv_rate_apply(c[i], a[i], 0.01, 10.0),
                                   np.linalg.solve(hessian(c[i], 0.01, 10.0), a[i]), rtol=1e-12)


def test_rate_term_bounds_the_step_of_the_command():
    # the integrator flying u_t = argmin (v = u_{t-1}): a jump of c by 180 degrees moves u by k |dc| / (1 + mu)
    rng = np.random.default_rng(32)
    a, b = np.zeros((1, 3)), np.zeros(1)
    c = rng.standard_normal((1, 3))
    c /= np.linalg.norm(c)
    u_prev, _ = qp_clf.as_rate_input(a, b, c, 0.2 * c, 0.2, 0.01, 10.0)   # steady state: u = k c
    np.testing.assert_allclose(u_prev, 0.2 * c, atol=1e-15)
    u, _ = qp_clf.as_rate_input(a, b, -c, u_prev, 0.2, 0.01, 10.0)
    np.testing.assert_allclose(np.linalg.norm(u - u_prev), 0.4 / 11, rtol=1e-12)


# ------------------------------------------------------------------------------ Params

def test_params_rules():
    Params(as_law="smooth", as_modes=3 * N - 3)
    for bad, field in [({"as_law": "soft"}, "as_law"), ({"as_modes": 0}, "as_modes"),
                       ({"as_modes": 3 * N - 2}, "as_modes"), ({"as_rate_weight": -1.0}, "as_rate_weight"),
                       ({"as_rate_weight": float("inf")}, "as_rate_weight"), ({"as_rate_weight": float("nan")},
                                                                             "as_rate_weight"),
                       ({"as_power": 0.0}, "as_power")]:
        with pytest.raises(ParamError) as exc:
            Params(**bad)
        assert exc.value.field == field and "\n" not in str(exc.value)
