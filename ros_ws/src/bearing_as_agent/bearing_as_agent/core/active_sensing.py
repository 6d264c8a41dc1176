"""Active-sensing gradient, eqs. (13)-(19), and the unit direction c_i of the QP (23).

Position-dependent part of lambda4' (13):  f(p) = sum_edges v4_ij^T Pi_ij v4_ij  (G and v4 held fixed).
Its gradient with respect to p_i (docs/method.md: the factor is 2/d, the paper writes 1/d; c_i is the same):

    g_i = sum_{j in N_i} (2 / d_ij) (beta_ij^T v4_ij) Pi_ij v4_ij,   v4_ij = v4_i - v4_j.

d_ij is the *estimated* distance |p_hat_j - p_hat_i| floored at d_min (distances are not measured).

Ties (basis independence). g is quadratic in v4: (beta^T v) Pi v = Pi (v v^T) beta. When lambda4 is tied
with other eigenvalues (gap below tie_tol, relative), we average g over an orthonormal basis {v^a} of the
tied eigenspace, i.e. replace v v^T by S = (1/m) sum_a v^a v^a^T, which depends only on the eigenspace
(its projector), not on the basis LAPACK happened to return. With no tie, m = 1 and this is the paper's law.
At G(0) = L (x) g0 I3 the average is exactly 0 (sum_a (beta^T e_a) Pi e_a = Pi beta = 0).

Direction: c_i = g_i / |g_i|, or 0 when |g_i| <= grad_eps * s_i, where s_i = sum_j (2/d_ij) tr S_ij is the
largest |g_i| could be for the current v4 (|Pi S beta| <= tr S). The threshold is thus relative to the scale
of v4 and of the distances, and rejects the normalized round-off that an (almost) exactly cancelling average
would otherwise turn into a unit vector.

The rule (2/d with d floored at d_min, the projection, the incidence sum) is written once, in
gradient_from_products; the batched forms and the per-drone form (drone i and its neighbours as a star) only
compute the products S_k beta_k and tr S_k it needs. direction_i_fast is the per-drone gradient and direction
in plain floats for the distributed agent, tested against gradient_i and direction.
"""
from __future__ import annotations

import math

import numpy as np

from .bearings import bearings, edge_vectors, incidence


def lambda4_rate_position_part(p: np.ndarray, v: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """f(p) = sum_k v_k^T Pi_k(p) v_k with v (..., N, 3) fixed (the part of (13) that depends on p)."""
    beta, _ = bearings(p, edges)
    w = edge_vectors(v, edges)
    return np.sum(np.sum(w * w, axis=-1) - np.sum(beta * w, axis=-1) ** 2, axis=-1)


def _moments(Wd: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    """S_k = sum_a weights_a w_k^a w_k^a^T from per-edge differences Wd (..., M, 3), or (..., M, 3, K) with
    weights (..., K); the sign of w_k does not matter."""
    if Wd.ndim >= 3 and weights is not None:
        return np.einsum("...mxa,...mya,...a->...mxy", Wd, Wd, weights)
    return Wd[..., :, None] * Wd[..., None, :]


def edge_moments(V: np.ndarray, weights: np.ndarray | None, edges: np.ndarray) -> np.ndarray:
    """S_k = sum_a weights_a w_k^a w_k^a^T with w_k^a = v^a_j - v^a_i: (..., M, 3, 3).
    V is (..., N, 3) for one vector (weights None) or (..., N, 3, K) for K vectors with weights (..., K)."""
    if V.ndim >= 3 and weights is not None:
        edges = np.asarray(edges, dtype=int)
        return _moments(V[..., edges[:, 1], :, :] - V[..., edges[:, 0], :, :], weights)
    return _moments(edge_vectors(V, edges), None)


def gradient_from_products(Sb: np.ndarray, trS: np.ndarray, beta: np.ndarray, d_hat: np.ndarray,
                            E: np.ndarray, d_min: float, edge_weight: np.ndarray | None):
    """(g, scale) from S_k beta_k (..., M, 3) and tr S_k (..., M): edge k = (i, j) adds
    q_k = (2/d) Pi_k S_k beta_k to g_i and -q_k to g_j (the derivative with respect to p_j has the opposite
    sign), and (2/d) tr S_k to both scales; d = max(d_hat_k, d_min)."""
    return gradient_from_edge_terms(*edge_terms(Sb, trS, beta, d_hat, d_min, edge_weight), E)


def edge_terms(Sb: np.ndarray, trS: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, d_min: float,
               edge_weight: np.ndarray | None):
    """Per edge k: (q_k = (2/d) Pi_k S_k beta_k (..., M, 3), (2/d) tr S_k (..., M)), d = max(d_hat_k, d_min),
    times edge_weight when given (gradient_from_products)."""
    inv = 2.0 / np.maximum(d_hat, d_min)
    if edge_weight is not None:
        inv = inv * edge_weight
    q = (Sb - beta * np.einsum("...mx,...mx->...m", beta, Sb)[..., None]) * inv[..., None]
    return q, trS * inv


def gradient_from_edge_terms(q: np.ndarray, t: np.ndarray, E: np.ndarray):
    """(g, scale): edge k = (i, j) adds q_k to g_i, -q_k to g_j and t_k to both scales (gradient_from_products)."""
    g = -np.matmul(E, q)
    scale = np.matmul(np.abs(E), t[..., None])[..., 0]
    return g, scale


def gradient_from_moments(S: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, edges: np.ndarray, n: int,
                          d_min: float, edge_weight: np.ndarray | None = None, E: np.ndarray | None = None):
    """(g (..., N, 3), scale (..., N)) from per-edge moments S (..., M, 3, 3), bearings beta_k (..., M, 3)
    and estimated distances d_hat (..., M) (the plain form: S_k formed)."""
    E = incidence(n, edges) if E is None else E
    Sb = np.matmul(S, beta[..., None])[..., 0]
    return gradient_from_products(Sb, np.trace(S, axis1=-2, axis2=-1), beta, d_hat, E, d_min, edge_weight)


def gradient_cluster(V: np.ndarray, weights: np.ndarray, beta: np.ndarray, d_hat: np.ndarray,
                     edges: np.ndarray, n: int, d_min: float, edge_weight: np.ndarray | None = None,
                     E: np.ndarray | None = None):
    """Same as gradient_from_moments(edge_moments(V, weights, edges), ...) without forming S_k:
    S_k beta_k = sum_a weights_a w_k^a (w_k^a . beta_k) and tr S_k = sum_a weights_a |w_k^a|^2.
    V (..., N, 3, K), weights (..., K). (The simulator's hot path; tested against the plain form.)"""
    E = incidence(n, edges) if E is None else E
    Sb, trS, _ = cluster_products(V, weights, beta, edges)
    return gradient_from_products(Sb, trS, beta, d_hat, E, d_min, edge_weight)


def cluster_products(V: np.ndarray, weights: np.ndarray, beta: np.ndarray, edges: np.ndarray):
    """(S_k beta_k (..., M, 3), tr S_k (..., M), w_k^a . beta_k (..., M, K)) of the tied cluster's moments
    S_k = sum_a weights_a w_k^a w_k^a^T, w_k^a = V_j^a - V_i^a, without forming S_k (gradient_cluster;
    core.sensing also needs tr(Pi_k S_k) = tr S_k - sum_a weights_a (w_k^a . beta_k)^2)."""
    edges = np.asarray(edges, dtype=int)
    Wd = V[..., edges[:, 1], :, :] - V[..., edges[:, 0], :, :]            # (..., M, 3, K)
    proj = np.einsum("...mxa,...mx->...ma", Wd, beta)
    Sb = np.einsum("...mxa,...ma->...mx", Wd, proj * weights[..., None, :])
    trS = np.einsum("...mxa,...mxa,...a->...m", Wd, Wd, weights)
    return Sb, trS, proj


def gradient(V: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, edges: np.ndarray, d_min: float,
             weights: np.ndarray | None = None, edge_weight: np.ndarray | None = None):
    """Active-sensing gradient for all drones: V = v4 (..., N, 3), or a basis of the tied cluster
    (..., N, 3, K) with weights (..., K) (1/m on the m tied vectors). Returns (g, scale)."""
    n = V.shape[-3] if (weights is not None and V.ndim >= 3) else V.shape[-2]
    S = edge_moments(V, weights, edges)
    return gradient_from_moments(S, beta, d_hat, edges, n, d_min, edge_weight)


def gradient_i(v_diff: np.ndarray, beta_nbrs: np.ndarray, d_hat_nbrs: np.ndarray, d_min: float,
               weights: np.ndarray | None = None):
    """One drone's gradient: drone i's row of the star i -> j (every edge leaves i: that row of E is -1).

    v_diff: v4_i - v4_j for each neighbour, (..., K, 3), or (..., K, 3, A) for A cluster vectors with
    weights (..., A); beta_nbrs: measured beta_ij (..., K, 3); d_hat_nbrs: |p_hat_j - p_hat_i| (..., K).
    Returns (g_i (..., 3), scale_i (...,))."""
    S = _moments(v_diff, weights)
    E_i = -np.ones((1, S.shape[-3]))
    g, scale = gradient_from_moments(S, beta_nbrs, d_hat_nbrs, None, 1, d_min, E=E_i)
    return g[..., 0, :], scale[..., 0]


def direction(g: np.ndarray, scale: np.ndarray, grad_eps: float) -> np.ndarray:
    """c_i = g_i/|g_i|, or 0 where |g_i| <= grad_eps * scale_i (or scale_i = 0)."""
    norm = np.sqrt(np.einsum("...x,...x->...", g, g))
    ok = (norm > grad_eps * scale) & (norm > 0.0)
    safe = np.where(ok, norm, 1.0)
    return np.where(ok[..., None], g / safe[..., None], 0.0)


def direction_i_fast(x_i, x_nbrs, scale_v, beta, p_hat_i, p_hat_nbrs, d_min, grad_eps) -> tuple:
    """gradient_i and direction for one drone in plain floats: g_i = sum_j (2/d_hat_ij) (beta^T v_ij) Pi_ij v_ij
    with v_ij = (x_i - x_j) * scale_v (= v4_i - v4_j, the agent's power-iteration vectors),
    d_hat_ij = max(|p_hat_j - p_hat_i|, d_min); c = g/|g| unless |g| <= grad_eps * sum_j (2/d_hat) |v_ij|^2.
    Returns (c, g, scale). Why plain floats: the agent calls it on 3-vectors with 2..6 neighbours, where numpy's
    per-call overhead is many times the arithmetic; tests/unit/test_core_active_sensing.py checks it against
    gradient_i and direction."""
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
