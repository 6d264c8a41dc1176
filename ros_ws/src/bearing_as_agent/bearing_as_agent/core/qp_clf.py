"""Formation task, the closed-form QP (23)-(28) with active sensing, and the CLF-only baseline.

With estimated positions, e_i = p_hat_i - p^d_i,
    a_i = sum_{j in N_i} (e_i - e_j),   b_i = 1/4 sum_{j in N_i} alpha(|e_i - e_j|^2),  alpha(x) = gamma x,
so the CLF constraint of (23) reads sum_i (a_i^T u_i + b_i) <= 0.
H_i = c_i c_i^T + eta (I - c_i c_i^T), applied in closed form: H_i^-1 x = (c.x) c + (x - (c.x) c)/eta
(valid for |c_i| = 1 and for c_i = 0, where H_i = eta I).

AS input (28):  u_i = k H_i^-1 c_i - max(0, S_num / S_den) H_i^-1 a_i,
    S_num = sum_i (k a_i^T H_i^-1 c_i + b_i),  S_den = sum_i a_i^T H_i^-1 a_i.
S_den = 0 means every a_i = 0 (H_i > 0), hence every b_i = 0: the constraint holds for any input and the QP's
optimum is the unconstrained u_i = k H_i^-1 c_i (docs/method.md; the paper sets the input to 0 there).
CLF-only: minimum-norm input under the same constraint, u_i = -max(0, sum b / sum |a|^2) a_i.
Distributed: the sums come from consensus estimates; divide by max(S_den_hat, eps).

Rate-bounded AS (the smooth law, docs/method.md, "Smooth active sensing"): the per-drone cost gains
1/2 mu |u_i - v_i|^2, v_i the drone's measured velocity, so
    H_i = c_i c_i^T + eta (I - c_i c_i^T) + mu I,   linear term q_i = k c_i + mu v_i,
    u_i = H_i^-1 q_i - max(0, S_num / S_den) H_i^-1 a_i,
    S_num = sum_i (a_i^T H_i^-1 q_i + b_i),  S_den = sum_i a_i^T H_i^-1 a_i
(as_rate_input; mu = 0 gives (28)). H_i^-1 x = (c.x) c / (1 + mu) + (x - (c.x) c) / (eta + mu).
"""
from __future__ import annotations

import numpy as np

from .bearings import edge_vectors, incidence


def formation_terms(p_hat: np.ndarray, p_des: np.ndarray, edges: np.ndarray, gamma: float,
                    edge_weight: np.ndarray | None = None, E: np.ndarray | None = None):
    """(a (..., N, 3), b (..., N)) from estimates (..., N, 3) and desired positions (N, 3) or (..., N, 3)."""
    n = p_hat.shape[-2]
    E = incidence(n, edges) if E is None else E
    return formation_terms_from_edges(edge_vectors(p_hat - p_des, edges), E, gamma, edge_weight)


def formation_terms_from_edges(z: np.ndarray, E: np.ndarray, gamma: float, edge_weight=None, sq=None):
    """(a, b) from the per-edge error differences z_k = e_j - e_i (..., M, 3) and the incidence matrix.
    `sq`: |z_k|^2 (..., M) when the caller has it (the engine's compiled form of this einsum)."""
    sq = np.einsum("...kx,...kx->...k", z, z) if sq is None else sq
    if edge_weight is not None:
        z = z * edge_weight[..., None]
        sq = sq * edge_weight
    a = np.matmul(E, z)                                     # a_i = sum_j (e_i - e_j) = (L e)_i
    b = 0.25 * gamma * np.matmul(np.abs(E), sq[..., None])[..., 0]
    return a, b


def formation_terms_i(e_i: np.ndarray, e_nbrs: np.ndarray, gamma: float):
    """One drone's (a_i (..., 3), b_i (...)) from its error e_i (..., 3) and neighbours' e_j (..., K, 3)."""
    return formation_terms_rel(e_i[..., None, :] - e_nbrs, gamma)


def formation_terms_rel(diff: np.ndarray, gamma: float):
    """One drone's (a_i, b_i) from its error differences e_i - e_j to its K neighbours, (..., K, 3)."""
    return diff.sum(axis=-2), 0.25 * gamma * np.sum(diff * diff, axis=(-2, -1))


def hinv_apply(c: np.ndarray, x: np.ndarray, eta: float) -> np.ndarray:
    """H_i^-1 x with H_i = c c^T + eta (I - c c^T), |c| in {0, 1}; (..., 3)."""
    cx = np.sum(c * x, axis=-1, keepdims=True) * c
    return cx + (x - cx) / eta


def as_terms(a: np.ndarray, b: np.ndarray, c: np.ndarray, k: float, eta: float):
    """Per-drone pieces of (28): (Hc = H^-1 c, Ha = H^-1 a, num_i = k a^T H^-1 c + b_i, den_i = a^T H^-1 a).
    These are what each drone contributes to the consensus on S_num, S_den.
    H^-1 c = c exactly, for |c| = 1 (c is an eigenvector of H with eigenvalue 1) and for c = 0."""
    Hc = np.array(c, dtype=float, copy=True)   # a copy: callers may modify it
    Ha = hinv_apply(c, a, eta)
    num = k * np.einsum("...x,...x->...", a, c) + b
    den = np.einsum("...x,...x->...", a, Ha)
    return Hc, Ha, num, den


def multiplier(S_num, S_den, eps: float = 0.0) -> np.ndarray:
    """Lagrange multiplier max(0, S_num / S_den) of the one-constraint QPs (27): S_den = 0 gives 0 (the
    unconstrained optimum) with exact sums; with eps > 0 (estimated sums) the denominator is floored at eps."""
    S_num = np.asarray(S_num, dtype=float)
    S_den = np.asarray(S_den, dtype=float)
    if eps > 0.0:
        return np.maximum(0.0, S_num) / np.maximum(S_den, eps)
    pos = S_den > 0.0
    return np.where(pos, np.maximum(0.0, S_num) / np.where(pos, S_den, 1.0), 0.0)


def as_input_from_sums(Hc: np.ndarray, Ha: np.ndarray, S_num, S_den, k: float, eps: float = 0.0):
    """u_i = k H^-1 c_i - max(0, S_num / S_den) H^-1 a_i. With eps > 0 (distributed), divides by
    max(S_den, eps); with eps = 0 (exact sums), S_den = 0 gives the unconstrained optimum."""
    lam = multiplier(S_num, S_den, eps)
    return k * Hc - lam[..., None] * Ha


def as_input(a: np.ndarray, b: np.ndarray, c: np.ndarray, k: float, eta: float):
    """Centralized AS input (28) for all drones: a, c (..., N, 3), b (..., N). Returns (u, lam) with
    lam = max(0, S_num/S_den) the Lagrange multiplier (27)."""
    return as_input_from_terms(*as_terms(a, b, c, k, eta), k)


def as_input_from_terms(Hc: np.ndarray, Ha: np.ndarray, num: np.ndarray, den: np.ndarray, k: float):
    """(u, lam) of as_input from the per-drone terms of as_terms (exact sums over the drones)."""
    lam = multiplier(num.sum(axis=-1), den.sum(axis=-1))
    return k * Hc - lam[..., None, None] * Ha, lam


def clf_input_from_sums(a_i: np.ndarray, S_b, S_aa, eps: float = 0.0):
    """CLF-only u_i = -max(0, S_b / S_aa) a_i from (estimated) sums S_b = sum b_i, S_aa = sum |a_i|^2."""
    return -multiplier(S_b, S_aa, eps)[..., None] * a_i


def clf_input(a: np.ndarray, b: np.ndarray):
    """Centralized CLF-only input for all drones: a (..., N, 3), b (..., N)."""
    return clf_input_from_sums(a, b.sum(axis=-1)[..., None], np.sum(a * a, axis=(-2, -1))[..., None])


def hinv_rate_apply(c: np.ndarray, x: np.ndarray, eta: float, mu: float) -> np.ndarray:
    """H_i^-1 x with H_i = c c^T + eta (I - c c^T) + mu I, |c| in {0, 1}; (..., 3)."""
    cx = np.sum(c * x, axis=-1, keepdims=True) * c
    return cx / (1.0 + mu) + (x - cx) / (eta + mu)


def as_rate_terms(a: np.ndarray, b: np.ndarray, c: np.ndarray, v: np.ndarray, k: float, eta: float, mu: float):
    """Per-drone pieces of the rate-bounded QP: (Hq = H^-1 (k c + mu v), Ha = H^-1 a, num_i = a^T Hq + b_i,
    den_i = a^T Ha), what each drone contributes to the sums S_num, S_den."""
    Hq = hinv_rate_apply(c, k * c + mu * v, eta, mu)
    Ha = hinv_rate_apply(c, a, eta, mu)
    num = np.einsum("...x,...x->...", a, Hq) + b
    den = np.einsum("...x,...x->...", a, Ha)
    return Hq, Ha, num, den


def as_rate_input_from_sums(Hq: np.ndarray, Ha: np.ndarray, S_num, S_den, eps: float = 0.0):
    """u_i = H^-1 q_i - max(0, S_num / S_den) H^-1 a_i from (estimated) sums; eps as in as_input_from_sums."""
    return Hq - multiplier(S_num, S_den, eps)[..., None] * Ha


def as_rate_input(a: np.ndarray, b: np.ndarray, c: np.ndarray, v: np.ndarray, k: float, eta: float, mu: float):
    """Centralized rate-bounded AS input for all drones: a, c, v (..., N, 3), b (..., N). Returns (u, lam)."""
    Hq, Ha, num, den = as_rate_terms(a, b, c, v, k, eta, mu)
    lam = multiplier(num.sum(axis=-1), den.sum(axis=-1))
    return Hq - lam[..., None, None] * Ha, lam
