"""Plain-float transcriptions of the core's per-drone formulas, for the Agent's hot path.

Why this file exists: an Agent works on 3-vectors and 2..6 neighbours, thousands of times per simulated
second. The core's per-drone functions (core.active_sensing.gradient_i, core.qp_clf.*, core.observer.
observer_rate_i, core.cbf.cbf_filter_i) are numpy with arbitrary batch axes; on such tiny arrays numpy's
per-call overhead (~1-2 us per ufunc) is 10-20x the arithmetic (profiled: 0.8 ms per agent step with the core
functions, bench_distributed.py). Each function below is the same formula as the core function it names,
written for one drone with Python floats; tests/unit/test_distributed_fastmath.py checks every one against the
core function on random instances (including c_i = 0, ties of the threshold, active and inactive CBF).
The CBF here only *detects* whether the drone's nominal input violates one of its constraints; the exact
projection QP (rare: only then) is the core's solver.
"""
from __future__ import annotations

import math


def gradient_direction(x_i, x_nbrs, scale_v, beta, p_hat_i, p_hat_nbrs, d_min, grad_eps):
    """c_i of core.active_sensing: g_i = sum_j (2/d_hat_ij) (beta^T v_ij) Pi_ij v_ij with v_ij = (x_i - x_j) *
    scale_v (= v4_i - v4_j), d_hat_ij = max(|p_hat_j - p_hat_i|, d_min); c = g/|g| unless
    |g| <= grad_eps * sum_j (2/d_hat) |v_ij|^2 (core.active_sensing.direction). Returns (c, g, scale)."""
    g0 = g1 = g2 = 0.0
    scale = 0.0
    xi0, xi1, xi2 = x_i
    ph0, ph1, ph2 = p_hat_i
    for xj, b, pj in zip(x_nbrs, beta, p_hat_nbrs):
        v0, v1, v2 = (xi0 - xj[0]) * scale_v, (xi1 - xj[1]) * scale_v, (xi2 - xj[2]) * scale_v
        d0, d1, d2 = pj[0] - ph0, pj[1] - ph1, pj[2] - ph2
        d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 2.0 / (d if d > d_min else d_min)
        bv = b[0] * v0 + b[1] * v1 + b[2] * v2
        # Pi (v v^T) beta = bv * (v - beta bv)
        f = bv * inv
        g0 += f * (v0 - b[0] * bv)
        g1 += f * (v1 - b[1] * bv)
        g2 += f * (v2 - b[2] * bv)
        scale += (v0 * v0 + v1 * v1 + v2 * v2) * inv
    norm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if norm > grad_eps * scale and norm > 0.0:
        return (g0 / norm, g1 / norm, g2 / norm), (g0, g1, g2), scale
    return (0.0, 0.0, 0.0), (g0, g1, g2), scale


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


def observer_rate(p_hat_i, p_hat_nbrs, beta, u, k_e):
    """core.observer.observer_rate_i: u_i - k_e sum_j Pi_ij (p_hat_i - p_hat_j)."""
    s0 = s1 = s2 = 0.0
    for pj, b in zip(p_hat_nbrs, beta):
        d0, d1, d2 = p_hat_i[0] - pj[0], p_hat_i[1] - pj[1], p_hat_i[2] - pj[2]
        bd = b[0] * d0 + b[1] * d1 + b[2] * d2
        s0 += d0 - b[0] * bd
        s1 += d1 - b[1] * bd
        s2 += d2 - b[2] * bd
    return (u[0] - k_e * s0, u[1] - k_e * s1, u[2] - k_e * s2)


def cbf_violated(u, rel, d_safe, gamma_c) -> bool:
    """Whether u violates one of drone i's CBF half-spaces 2 r^T u <= gamma_c/2 (|r|^2 - D_s^2)
    (core.cbf.constraints), with the core solver's tolerance 1e-9 (1 + |b| + |A| |u|)."""
    un = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    ds2 = d_safe * d_safe
    for r in rel:
        r0, r1, r2 = r[0], r[1], r[2]
        rr = r0 * r0 + r1 * r1 + r2 * r2
        bk = 0.5 * gamma_c * (rr - ds2)
        lhs = 2.0 * (r0 * u[0] + r1 * u[1] + r2 * u[2])
        if lhs > bk + 1e-9 * (1.0 + abs(bk) + 2.0 * math.sqrt(rr) * un):
            return True
    return False
