"""Observability Gramian with forgetting, eq. (9):  G' = -rho G + L_beta(p(t)).

G stays a matrix-weighted Laplacian of the graph (paper eqs. (10)-(11)), so it is stored per edge:
W (..., M, 3, 3) with [G]_ij = -W_k and [G]_ii = sum_k W_k, W(0) = g0 I3, W_k' = -rho W_k + Pi_k.

lambda4 is the smallest eigenvalue of G on the complement of the translations span(1 (x) I3): with an
orthonormal basis Q (3N, 3N-3) of that complement we diagonalize Q^T G Q, so the three structural zeros
never mix numerically with a small lambda4 (docs/method.md, pitfalls).

blocks_step_i_fast is the Euler step of (9) for one drone's blocks in plain floats (the distributed agent's),
tested against blocks_rate.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .bearings import incidence, laplacian_from_blocks


def initial_blocks(m: int, g0: float, batch: tuple = ()) -> np.ndarray:
    """W(0) = g0 I3 on each of the m edges: (*batch, m, 3, 3)."""
    return np.broadcast_to(g0 * np.eye(3), tuple(batch) + (m, 3, 3)).copy()


def blocks_rate(W: np.ndarray, Pi: np.ndarray, rho: float, edge_weight: np.ndarray | None = None) -> np.ndarray:
    """W_k' = -rho W_k + Pi_k, eq. (9) per edge (edge_weight (..., M) masks absent edges)."""
    if edge_weight is not None:
        Pi = Pi * edge_weight[..., None, None]
    return -rho * W + Pi


def blocks_step_i_fast(W, beta, rho: float, dt: float) -> list:
    """One explicit Euler step of (9), W_k <- W_k + dt (-rho W_k + Pi_k) = (1 - rho dt) W_k + dt (I3 - b b^T),
    for one drone's edge blocks in plain floats: W a list of symmetric blocks as 6 floats (xx, xy, xz, yy, yz,
    zz), beta the measured bearings of the same edges (3 floats each). Returns the new list.
    Why plain floats: the agent steps its 2..6 blocks every control step, where numpy's per-call overhead is
    many times the arithmetic; tests/unit/test_core_gramian_observer.py checks it against blocks_rate."""
    keep = 1.0 - rho * dt
    out = []
    for Wk, (bx, by, bz) in zip(W, beta):
        out.append([keep * Wk[0] + dt * (1.0 - bx * bx), keep * Wk[1] - dt * bx * by, keep * Wk[2] - dt * bx * bz,
                    keep * Wk[3] + dt * (1.0 - by * by), keep * Wk[4] - dt * by * bz,
                    keep * Wk[5] + dt * (1.0 - bz * bz)])
    return out


def assemble(W: np.ndarray, edges: np.ndarray, n: int) -> np.ndarray:
    """Dense G (..., 3n, 3n) from per-edge blocks."""
    return laplacian_from_blocks(W, edges, n)


@lru_cache(maxsize=32)
def _complement_basis(n: int) -> np.ndarray:
    # Orthonormal basis of 1_N^perp (Helmert-like, from a QR of [1, I]), then (x) I3.
    A = np.concatenate([np.ones((n, 1)), np.eye(n)[:, : n - 1]], axis=1)
    Qn, _ = np.linalg.qr(A)
    return np.kron(Qn[:, 1:], np.eye(3))


@lru_cache(maxsize=32)
def _deflated_plan(n: int, edges_key: bytes) -> np.ndarray:
    # S_k = q_k q_k^T, q_k = Qn^T (e_j - e_i): the edge's rank-one Laplacian seen in the complement basis
    edges = np.frombuffer(edges_key, dtype=np.int64).reshape(-1, 2)
    q = _complement_basis(n)[0::3, 0::3].T @ incidence(n, edges)          # (n-1, M)
    return np.einsum("ak,bk->kab", q, q).reshape(len(edges), (n - 1) ** 2)


def assemble_deflated(W: np.ndarray, edges: np.ndarray, n: int) -> np.ndarray:
    """Q^T G Q (..., 3n-3, 3n-3) straight from the (symmetric) per-edge blocks, Q = translation_complement(n):
    sum_k S_k (x) W_k with S_k = Qn^T d_k d_k^T Qn. Cheaper than assembling G and projecting it, and what
    every eigen-solve needs (the translations are never formed, so they cannot mix with lambda4)."""
    Kx = deflated_products(W, edges, n)
    k = n - 1
    return np.moveaxis(Kx, (-4, -3), (-3, -1)).reshape(Kx.shape[:-4] + (3 * k, 3 * k))


def deflated_products(W: np.ndarray, edges: np.ndarray, n: int) -> np.ndarray:
    """The numbers of assemble_deflated before its axes are interleaved: sum_k W_k[x, y] S_k[a, b] as
    (..., 3, 3, n-1, n-1) (axes x, y, a, b) = [Q^T G Q][3a + x, 3b + y], for a caller that interleaves them
    itself."""
    edges = np.ascontiguousarray(np.asarray(edges, dtype=np.int64).reshape(-1, 2))
    W = np.asarray(W, dtype=float)
    batch, m, k = W.shape[:-3], edges.shape[0], n - 1
    S = _deflated_plan(n, edges.tobytes())
    Kx = np.matmul(np.swapaxes(W.reshape(batch + (m, 9)), -1, -2), S)   # (..., 9 = (x, y), k*k = (a, b))
    return Kx.reshape(batch + (3, 3, k, k))


def spectrum_deflated(Gd: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """spectrum() from Gd = assemble_deflated(...): eigenvalues ascending and eigenvectors lifted to R^3N."""
    w, Vc = np.linalg.eigh(Gd)
    return w, _complement_basis(n) @ Vc


def translation_complement(n: int) -> np.ndarray:
    """Q (3n, 3n-3): orthonormal basis of the complement of the translations span(1_N (x) I3)."""
    return _complement_basis(n).copy()


def spectrum(G: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (..., 3N-3) ascending and unit eigenvectors (..., 3N, 3N-3) of G restricted to the
    complement of the translations (exact eigh of Q^T G Q). w[..., 0] is lambda4, w[..., 1] lambda5."""
    n = G.shape[-1] // 3 if n is None else n
    Q = _complement_basis(n)
    w, Vc = np.linalg.eigh(Q.T @ G @ Q)
    return w, Q @ Vc


def tie_mask(w: np.ndarray, tie_tol: float, eps: float = 1e-12) -> np.ndarray:
    """Eigenvalues tied with lambda4 = w[..., 0]: (w_j - lambda4) <= tie_tol * max(|lambda4|, eps).
    Returns a bool mask (..., K); entry 0 is always True."""
    lam4 = w[..., :1]
    return (w - lam4) <= tie_tol * np.maximum(np.abs(lam4), eps)


def cluster_weights(w: np.ndarray, tie_tol: float, mask: np.ndarray | None = None, size: np.ndarray | None = None):
    """(weights (..., K), size (...,)): weight 1/m on each of the m eigenvectors tied with lambda4, 0 elsewhere.
    Averaging the gradient with these weights is basis independent (see active_sensing).
    `mask`: a tie_mask(w, tie_tol) already computed; `size`: its count mask.sum(axis=-1)."""
    mask = tie_mask(w, tie_tol) if mask is None else mask
    size = mask.sum(axis=-1) if size is None else size
    return mask / size[..., None], size
