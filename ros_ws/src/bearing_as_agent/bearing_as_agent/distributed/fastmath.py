"""Plain-float transcriptions of core.qp_clf's per-drone formulas, for the Agent's hot path.

Why this file exists: an Agent works on 3-vectors and 2..6 neighbours, thousands of times per simulated
second, where numpy's per-call overhead (~1-2 us per ufunc) is 10-20x the arithmetic (profiled: 0.8 ms per
agent step with the numpy forms, `python -m bearing_as_sim.bench distributed`). Each function below is the
same formula as the core.qp_clf function it names, written for one drone with Python floats;
tests/unit/test_distributed_fastmath.py checks every one against it on random instances. (The plain-float
forms of the observer, the active-sensing gradient, the Gramian step and the CBF check sit beside their
formulas in core/observer.py, core/active_sensing.py, core/gramian.py and core/cbf.py; these belong beside
core/qp_clf.py the same way.)
"""
from __future__ import annotations


def formation_terms(p_hat_i, p_des_i, p_hat_nbrs, p_des_nbrs, gamma):
    """core.qp_clf.formation_terms_i: a_i = sum_j (e_i - e_j), b_i = gamma/4 sum_j |e_i - e_j|^2."""
    e0, e1, e2 = p_hat_i[0] - p_des_i[0], p_hat_i[1] - p_des_i[1], p_hat_i[2] - p_des_i[2]
    a0 = a1 = a2 = 0.0
    sq = 0.0
    for pj, dj in zip(p_hat_nbrs, p_des_nbrs):
        f0, f1, f2 = e0 - (pj[0] - dj[0]), e1 - (pj[1] - dj[1]), e2 - (pj[2] - dj[2])
        a0 += f0
        a1 += f1
        a2 += f2
        sq += f0 * f0 + f1 * f1 + f2 * f2
    return (a0, a1, a2), 0.25 * gamma * sq


def hinv(c, x, eta):
    """core.qp_clf.hinv_apply: H^-1 x = (c.x) c + (x - (c.x) c) / eta."""
    cx = c[0] * x[0] + c[1] * x[1] + c[2] * x[2]
    p0, p1, p2 = cx * c[0], cx * c[1], cx * c[2]
    return (p0 + (x[0] - p0) / eta, p1 + (x[1] - p1) / eta, p2 + (x[2] - p2) / eta)


def as_terms(a, b, c, k, eta):
    """core.qp_clf.as_terms: (H^-1 c, H^-1 a, num = k a.H^-1 c + b, den = a.H^-1 a)."""
    Hc = hinv(c, c, eta)
    Ha = hinv(c, a, eta)
    num = k * (a[0] * Hc[0] + a[1] * Hc[1] + a[2] * Hc[2]) + b
    den = a[0] * Ha[0] + a[1] * Ha[1] + a[2] * Ha[2]
    return Hc, Ha, num, den


def multiplier(num, den, eps):
    """core.qp_clf.multiplier with eps > 0 (estimated sums): max(0, num) / max(den, eps)."""
    return max(0.0, num) / max(den, eps)


def hinv_rate(c, x, eta, mu):
    """core.qp_clf.hinv_rate_apply: H^-1 x = (c.x) c / (1 + mu) + (x - (c.x) c) / (eta + mu), |c| in {0, 1}."""
    cx = c[0] * x[0] + c[1] * x[1] + c[2] * x[2]
    p0, p1, p2 = cx * c[0], cx * c[1], cx * c[2]
    s, t = 1.0 + mu, eta + mu
    return (p0 / s + (x[0] - p0) / t, p1 / s + (x[1] - p1) / t, p2 / s + (x[2] - p2) / t)


def as_rate_terms(a, b, c, v, k, eta, mu):
    """core.qp_clf.as_rate_terms: (H^-1 q with q = k c + mu v, H^-1 a, num = a.H^-1 q + b, den = a.H^-1 a)."""
    q = (k * c[0] + mu * v[0], k * c[1] + mu * v[1], k * c[2] + mu * v[2])
    Hq = hinv_rate(c, q, eta, mu)
    Ha = hinv_rate(c, a, eta, mu)
    num = a[0] * Hq[0] + a[1] * Hq[1] + a[2] * Hq[2] + b
    den = a[0] * Ha[0] + a[1] * Ha[1] + a[2] * Ha[2]
    return Hq, Ha, num, den
