"""Distributed bearing-only observer, eq. (8):  p_hat' = u - k_e L_beta(p) p_hat.

Per drone: p_hat_i' = u_i - k_e sum_{j in N_i} Pi_ij (p_hat_i - p_hat_j), with the *measured* bearings (they
give Pi_ij) and the *applied* input u_i (after the safety filter). The error e = p_hat - p obeys
e' = -k_e L_beta e, and since 1^T (x) I3 L_beta = 0 its mean never changes.

The rule is written once, in observer_rate_from_edges; observer_rate and observer_rate_i only arrange their
inputs for it (the whole graph, or one drone and its neighbours as a star). observer_rate_i_fast is the same
formula in plain floats for the distributed agent, tested against observer_rate_i.
"""
from __future__ import annotations

import numpy as np

from .bearings import edge_vectors, incidence


def observer_rate_from_edges(z: np.ndarray, u: np.ndarray, beta: np.ndarray, E: np.ndarray, k_e: float,
                             edge_weight: np.ndarray | None = None, Pz: np.ndarray | None = None) -> np.ndarray:
    """Eq. (8) from the per-edge estimate differences z_k = p_hat_j - p_hat_i (..., M, 3), the applied inputs
    u (..., N, 3), the measured bearings beta (..., M, 3) and the incidence matrix E (N, M). `Pz`: the
    projection project_edges(z, beta, edge_weight) when the caller has it (the engine's compiled form)."""
    Pz = project_edges(z, beta, edge_weight) if Pz is None else Pz
    return u - k_e * np.matmul(E, Pz)                    # L_beta p_hat = E (Pi z)


def project_edges(z: np.ndarray, beta: np.ndarray, edge_weight: np.ndarray | None = None) -> np.ndarray:
    """Pi_k z_k (..., M, 3) without forming Pi, times edge_weight (..., M) when given."""
    Pz = z - beta * np.einsum("...kx,...kx->...k", beta, z)[..., None]
    if edge_weight is not None:
        Pz = Pz * edge_weight[..., None]
    return Pz


def observer_rate(p_hat: np.ndarray, u: np.ndarray, beta: np.ndarray, edges: np.ndarray,
                  k_e: float, edge_weight: np.ndarray | None = None, E: np.ndarray | None = None) -> np.ndarray:
    """p_hat' (..., N, 3) from estimates p_hat (..., N, 3), applied inputs u (..., N, 3) and measured bearings
    beta (..., M, 3) of the edges. `edge_weight` (..., M) in {0, 1} masks edges (used when runs of different
    graphs share one batch over all pairs); `E` is the cached incidence matrix."""
    n = p_hat.shape[-2]
    E = incidence(n, edges) if E is None else E
    return observer_rate_from_edges(edge_vectors(p_hat, edges), u, beta, E, k_e, edge_weight)


def observer_rate_i(p_hat_i: np.ndarray, p_hat_nbrs: np.ndarray, beta_nbrs: np.ndarray, u_i: np.ndarray,
                    k_e: float) -> np.ndarray:
    """One drone's eq. (8): p_hat_i (..., 3), neighbours' p_hat_j (..., K, 3) and measured bearings
    beta_ij (..., K, 3) in sorted-id order, its applied input u_i (..., 3).
    Drone i's row of the star i -> j: every edge leaves i, so that row of E is -1 on each edge."""
    z = p_hat_nbrs - p_hat_i[..., None, :]
    E_i = -np.ones((1, z.shape[-2]))
    return observer_rate_from_edges(z, u_i[..., None, :], beta_nbrs, E_i, k_e)[..., 0, :]


def observer_rate_i_fast(p_hat_i, p_hat_nbrs, beta, u, k_e) -> tuple:
    """observer_rate_i for one drone in plain floats (sequences of 3): u_i - k_e sum_j Pi_ij (p_hat_i - p_hat_j).
    Why: the agent calls it on 3-vectors with 2..6 neighbours, where numpy's per-call overhead is many times
    the arithmetic; tests/unit/test_core_gramian_observer.py checks it against observer_rate_i."""
    s0 = s1 = s2 = 0.0
    for pj, b in zip(p_hat_nbrs, beta):
        d0, d1, d2 = p_hat_i[0] - pj[0], p_hat_i[1] - pj[1], p_hat_i[2] - pj[2]
        bd = b[0] * d0 + b[1] * d1 + b[2] * d2
        s0 += d0 - b[0] * bd
        s1 += d1 - b[1] * bd
        s2 += d2 - b[2] * bd
    return (u[0] - k_e * s0, u[1] - k_e * s1, u[2] - k_e * s2)
