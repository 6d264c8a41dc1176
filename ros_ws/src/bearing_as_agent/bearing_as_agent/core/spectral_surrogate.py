"""Smooth spectral surrogate of lambda4 for the smooth AS law (docs/method.md, "Smooth active sensing").

Over the K lowest non-trivial eigenvalues lambda_1 <= ... <= lambda_K of G (lambda_1 is the paper's lambda4),
the power mean with exponent -r,

    F(lambda) = (sum_k lambda_k^-r)^(-1/r),     pi_k = dF/dlambda_k = (F / lambda_k)^(r+1)  in (0, 1],

is a symmetric, smooth function of the eigenvalues, so F(G) is differentiable in G wherever the window does not
cut a tie (lambda_K < lambda_{K+1}), in particular through any tie inside the window: there the pi_k of the
tied eigenvalues are equal and sum_k pi_k v_k v_k^T depends on the eigenspace only, not on the basis that
LAPACK returns. F <= lambda_1 <= K^(1/r) F, and F -> lambda_1 as r -> infinity.

Its rate is F' = sum_k pi_k lambda_k' = sum_k pi_k (-rho lambda_k + v_k^T L_beta v_k), so the gradient the
smooth law ascends is sum_k pi_k grad lambda_k', with grad lambda_k' the per-eigenvector gradient of
core/active_sensing.py (13)-(19): the tie average's weights 1/m are replaced by pi_k on the K lowest vectors,
and the same gradient functions (batched, per drone, weighted by the camera model) take them.

Computed without overflow for any scale of G: F = lambda_1 (sum_k (lambda_1 / lambda_k)^r)^(-1/r), and the
eigenvalues are floored at LAMBDA_FLOOR times the largest of the window (G is positive definite off the
translations; the floor only keeps round-off from dividing by zero).
"""
from __future__ import annotations

import numpy as np

from . import active_sensing

LAMBDA_FLOOR = 1e-12


def surrogate_weights(lam: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(F (...,), pi (..., K)) from the K lowest non-trivial eigenvalues lam (..., K), ascending."""
    lam = np.asarray(lam, dtype=float)
    lam = np.maximum(lam, LAMBDA_FLOOR * np.max(np.abs(lam), axis=-1, keepdims=True))
    lo = np.min(lam, axis=-1, keepdims=True)
    ratio = lo / lam                                            # in (0, 1]
    s = np.sum(ratio ** r, axis=-1, keepdims=True)              # in [1, K]
    F = lo * s ** (-1.0 / r)
    pi = (F / lam) ** (r + 1.0)
    return F[..., 0], pi


def surrogate(lam: np.ndarray, r: float) -> np.ndarray:
    """F = (sum_k lambda_k^-r)^(-1/r) of the K lowest non-trivial eigenvalues lam (..., K)."""
    return surrogate_weights(lam, r)[0]


def lowest_pairs(Gd: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """The K lowest eigenpairs of the deflated Gramian Gd = Q^T G Q (..., 3N-3, 3N-3) by exact eigh:
    (lam (..., K), Vc (..., 3N-3, K))."""
    w, V = np.linalg.eigh(Gd)
    return w[..., :K], V[..., :K]


def gradient(V: np.ndarray, lam: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, edges: np.ndarray, n: int,
             d_min: float, r: float, edge_weight: np.ndarray | None = None, E: np.ndarray | None = None):
    """sum_k pi_k grad lambda_k' for all drones: V (..., N, 3, K) the K lowest eigenvectors lifted to R^3N,
    lam (..., K) their eigenvalues. Returns (g (..., N, 3), scale (..., N)) as active_sensing.gradient_cluster."""
    _, pi = surrogate_weights(lam, r)
    return active_sensing.gradient_cluster(V, pi, beta, d_hat, edges, n, d_min, edge_weight, E)


def gradient_i(v_diff: np.ndarray, lam: np.ndarray, beta_nbrs: np.ndarray, d_hat_nbrs: np.ndarray, d_min: float,
               r: float):
    """One drone's sum_k pi_k grad_i lambda_k': v_diff (..., J, 3, K) the differences v_k,i - v_k,j to its J
    neighbours of each of the K vectors, lam (..., K). Returns (g_i (..., 3), scale_i (...,))."""
    _, pi = surrogate_weights(lam, r)
    return active_sensing.gradient_i(v_diff, beta_nbrs, d_hat_nbrs, d_min, weights=pi)
