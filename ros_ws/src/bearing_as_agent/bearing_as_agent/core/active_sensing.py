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
"""
from __future__ import annotations

import numpy as np

from .bearings import edge_vectors, incidence


def lambda4_rate_position_part(p: np.ndarray, v: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """f(p) = sum_k v_k^T Pi_k(p) v_k with v (..., N, 3) fixed (the part of (13) that depends on p)."""
    rel = edge_vectors(p, edges)
    beta = rel / np.linalg.norm(rel, axis=-1, keepdims=True)
    w = edge_vectors(v, edges)
    return np.sum(np.sum(w * w, axis=-1) - np.sum(beta * w, axis=-1) ** 2, axis=-1)


def edge_moments(V: np.ndarray, weights: np.ndarray | None, edges: np.ndarray) -> np.ndarray:
    """S_k = sum_a weights_a w_k^a w_k^a^T with w_k^a = v^a_j - v^a_i: (..., M, 3, 3).
    V is (..., N, 3) for one vector (weights None) or (..., N, 3, K) for K vectors with weights (..., K)."""
    edges = np.asarray(edges, dtype=int)
    if V.ndim >= 3 and weights is not None:
        Wd = V[..., edges[:, 1], :, :] - V[..., edges[:, 0], :, :]         # (..., M, 3, K)
        return np.einsum("...mxa,...mya,...a->...mxy", Wd, Wd, weights)
    w = V[..., edges[:, 1], :] - V[..., edges[:, 0], :]
    return w[..., :, None] * w[..., None, :]


def gradient_from_moments(S: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, edges: np.ndarray, n: int,
                          d_min: float, edge_weight: np.ndarray | None = None, E: np.ndarray | None = None):
    """(g (..., N, 3), scale (..., N)) from per-edge moments S (..., M, 3, 3), bearings beta_k (..., M, 3)
    and estimated distances d_hat (..., M). Edge k = (i, j) adds q_k = (2/d) Pi_k S_k beta_k to g_i and
    -q_k to g_j (the derivative with respect to p_j has the opposite sign)."""
    E = incidence(n, edges) if E is None else E
    inv = 2.0 / np.maximum(d_hat, d_min)
    if edge_weight is not None:
        inv = inv * edge_weight
    Sb = np.matmul(S, beta[..., None])[..., 0]
    q = (Sb - beta * np.sum(beta * Sb, axis=-1, keepdims=True)) * inv[..., None]
    g = -np.matmul(E, q)
    trS = np.trace(S, axis1=-2, axis2=-1) * inv
    scale = np.matmul(np.abs(E), trS[..., None])[..., 0]
    return g, scale


def gradient_cluster(V: np.ndarray, weights: np.ndarray, beta: np.ndarray, d_hat: np.ndarray,
                     edges: np.ndarray, n: int, d_min: float, edge_weight: np.ndarray | None = None,
                     E: np.ndarray | None = None):
    """Same as gradient_from_moments(edge_moments(V, weights, edges), ...) without forming S_k:
    S_k beta_k = sum_a weights_a w_k^a (w_k^a . beta_k) and tr S_k = sum_a weights_a |w_k^a|^2.
    V (..., N, 3, K), weights (..., K). (The simulator's hot path; tested against the plain form.)"""
    E = incidence(n, edges) if E is None else E
    edges = np.asarray(edges, dtype=int)
    Wd = V[..., edges[:, 1], :, :] - V[..., edges[:, 0], :, :]            # (..., M, 3, K)
    proj = np.einsum("...mxa,...mx->...ma", Wd, beta) * weights[..., None, :]
    Sb = np.einsum("...mxa,...ma->...mx", Wd, proj)
    trS = np.einsum("...mxa,...mxa,...a->...m", Wd, Wd, weights)
    inv = 2.0 / np.maximum(d_hat, d_min)
    if edge_weight is not None:
        inv = inv * edge_weight
    q = (Sb - beta * np.einsum("...mx,...mx->...m", beta, Sb)[..., None]) * inv[..., None]
    g = -np.matmul(E, q)
    scale = np.matmul(np.abs(E), (trS * inv)[..., None])[..., 0]
    return g, scale


def gradient(V: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, edges: np.ndarray, d_min: float,
             weights: np.ndarray | None = None, edge_weight: np.ndarray | None = None):
    """Active-sensing gradient for all drones: V = v4 (..., N, 3), or a basis of the tied cluster
    (..., N, 3, K) with weights (..., K) (1/m on the m tied vectors). Returns (g, scale)."""
    n = V.shape[-3] if (weights is not None and V.ndim >= 3) else V.shape[-2]
    S = edge_moments(V, weights, edges)
    return gradient_from_moments(S, beta, d_hat, edges, n, d_min, edge_weight)


def gradient_i(v_diff: np.ndarray, beta_nbrs: np.ndarray, d_hat_nbrs: np.ndarray, d_min: float,
               weights: np.ndarray | None = None):
    """One drone's gradient (per-drone form for the distributed agent).

    v_diff: v4_i - v4_j for each neighbour, (..., K, 3), or (..., K, 3, A) for A cluster vectors with
    weights (..., A); beta_nbrs: measured beta_ij (..., K, 3); d_hat_nbrs: |p_hat_j - p_hat_i| (..., K).
    Returns (g_i (..., 3), scale_i (...,))."""
    if weights is not None:
        S = np.einsum("...kxa,...kya,...a->...kxy", v_diff, v_diff, weights)
    else:
        S = v_diff[..., :, None] * v_diff[..., None, :]
    inv = 2.0 / np.maximum(d_hat_nbrs, d_min)
    Sb = np.matmul(S, beta_nbrs[..., None])[..., 0]
    q = (Sb - beta_nbrs * np.sum(beta_nbrs * Sb, axis=-1, keepdims=True)) * inv[..., None]
    scale = np.sum(np.trace(S, axis1=-2, axis2=-1) * inv, axis=-1)
    return q.sum(axis=-2), scale


def direction(g: np.ndarray, scale: np.ndarray, grad_eps: float) -> np.ndarray:
    """c_i = g_i/|g_i|, or 0 where |g_i| <= grad_eps * scale_i (or scale_i = 0)."""
    norm = np.sqrt(np.einsum("...x,...x->...", g, g))
    ok = (norm > grad_eps * scale) & (norm > 0.0)
    safe = np.where(ok, norm, 1.0)
    return np.where(ok[..., None], g / safe[..., None], 0.0)
