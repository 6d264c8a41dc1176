"""Distributed bearing-only observer, eq. (8):  p_hat' = u - k_e L_beta(p) p_hat.

Per drone: p_hat_i' = u_i - k_e sum_{j in N_i} Pi_ij (p_hat_i - p_hat_j), with the *measured* bearings (they
give Pi_ij) and the *applied* input u_i (after the safety filter). The error e = p_hat - p obeys
e' = -k_e L_beta e, and since 1^T (x) I3 L_beta = 0 its mean never changes.
"""
from __future__ import annotations

import numpy as np

from .bearings import edge_vectors, incidence, projectors


def observer_rate(p_hat: np.ndarray, u: np.ndarray, beta: np.ndarray, edges: np.ndarray,
                  k_e: float, edge_weight: np.ndarray | None = None, E: np.ndarray | None = None) -> np.ndarray:
    """p_hat' (..., N, 3) from estimates p_hat (..., N, 3), applied inputs u (..., N, 3) and measured bearings
    beta (..., M, 3) of the edges. `edge_weight` (..., M) in {0, 1} masks edges (used when runs of different
    graphs share one batch over all pairs); `E` is the cached incidence matrix."""
    n = p_hat.shape[-2]
    E = incidence(n, edges) if E is None else E
    return observer_rate_from_edges(edge_vectors(p_hat, edges), u, beta, E, k_e, edge_weight)


def observer_rate_from_edges(z: np.ndarray, u: np.ndarray, beta: np.ndarray, E: np.ndarray, k_e: float,
                             edge_weight: np.ndarray | None = None) -> np.ndarray:
    """Eq. (8) from the per-edge estimate differences z_k = p_hat_j - p_hat_i (..., M, 3)."""
    Pz = z - beta * np.einsum("...kx,...kx->...k", beta, z)[..., None]   # Pi_k z_k without forming Pi
    if edge_weight is not None:
        Pz = Pz * edge_weight[..., None]
    return u - k_e * np.matmul(E, Pz)                    # L_beta p_hat = E (Pi z)


def observer_rate_i(p_hat_i: np.ndarray, p_hat_nbrs: np.ndarray, beta_nbrs: np.ndarray, u_i: np.ndarray,
                    k_e: float) -> np.ndarray:
    """One drone's eq. (8): p_hat_i (..., 3), neighbours' p_hat_j (..., K, 3) and measured bearings
    beta_ij (..., K, 3) in sorted-id order, its applied input u_i (..., 3)."""
    diff = p_hat_i[..., None, :] - p_hat_nbrs
    Pd = np.matmul(projectors(beta_nbrs), diff[..., None])[..., 0]
    return u_i - k_e * Pd.sum(axis=-2)
