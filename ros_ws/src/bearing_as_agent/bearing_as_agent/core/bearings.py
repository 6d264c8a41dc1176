"""Bearings (2), projectors and the bearing Laplacian L_beta (Section II-C).

Edge k = (i, j), i < j, has bearing beta_k = (p_j - p_i) / d_k. The signed incidence matrix used throughout
the core is E[i, k] = -1, E[j, k] = +1, so that E^T p stacks p_j - p_i and L = E diag(w) E^T.
All functions accept arbitrary leading batch axes (runs).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

_EINSUM3_ORDER = None


def einsum3_order_holds() -> bool:
    """Whether numpy's einsum, summing products over an axis of 3 (the signatures of bearings() and of
    core.cbf's solver), adds them as (x + z) + y here: its two-lane loop puts x and z in one lane. Plain-float
    forms that must give einsum's numbers bit for bit use that order only if this holds (checked once, on
    random products of mixed magnitudes, where the orders differ), else they leave the work to numpy."""
    global _EINSUM3_ORDER
    if _EINSUM3_ORDER is None:
        rng = np.random.default_rng(0)
        A = rng.standard_normal((1, 64, 3)) * 10.0 ** rng.integers(-4, 5, size=(1, 64, 3))
        U = A[:, :1, :] * rng.standard_normal((1, 1, 3))
        t = (A * A)[0].tolist(), (A * U[:, 0][:, None, :])[0].tolist(), (U * A)[0].tolist()
        got = (np.einsum("bkx,bkx->bk", A, A)[0].tolist(), np.einsum("bkx,bx->bk", A, U[:, 0])[0].tolist(),
               np.einsum("bpx,bkx->bpk", U, A)[0, 0].tolist(), np.einsum("bx,bx->b", A[0], A[0]).tolist(),
               np.einsum("...x,...x->...", A[0], A[0]).tolist(), np.einsum("ijx,ijx->ij", A, A)[0].tolist())
        want = [[(q[0] + q[2]) + q[1] for q in x] for x in (t[0], t[1], t[2], t[0], t[0], t[0])]
        _EINSUM3_ORDER = [list(g) for g in got] == want
    return _EINSUM3_ORDER


def incidence(n: int, edges: np.ndarray) -> np.ndarray:
    """Signed incidence matrix (n, M): E[i, k] = -1, E[j, k] = +1 for edge k = (i, j)."""
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    E = np.zeros((n, len(edges)))
    k = np.arange(len(edges))
    E[edges[:, 0], k] = -1.0
    E[edges[:, 1], k] = 1.0
    return E


def edge_vectors(p: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """p_j - p_i per edge: (..., M, 3) from positions (..., N, 3)."""
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    return p[..., edges[:, 1], :] - p[..., edges[:, 0], :]


def bearings(p: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(beta (..., M, 3), d (..., M)): unit bearing beta_k = (p_j - p_i)/d_k and distance d_k, eq. (2)."""
    rel = edge_vectors(p, edges)
    d = np.sqrt(np.einsum("...x,...x->...", rel, rel))
    return rel / d[..., None], d


_I3 = np.eye(3)
_I3.flags.writeable = False    # one shared identity (projectors runs every step of every engine)


def projectors(beta: np.ndarray) -> np.ndarray:
    """Orthogonal projectors Pi = I3 - beta beta^T, (..., 3, 3) per bearing (..., 3)."""
    return _I3 - beta[..., :, None] * beta[..., None, :]


@lru_cache(maxsize=64)
def _scatter_plan(n: int, edges_key: bytes):
    """Flat indices into a (3n*3n) matrix for the off-diagonal blocks (i, j), (j, i) of every edge, a
    permutation that transposes a flattened 3x3 block, the diagonal-block indices, and |E|."""
    edges = np.frombuffer(edges_key, dtype=np.int64).reshape(-1, 2)
    x, y = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    x, y = x.reshape(-1), y.reshape(-1)
    i, j = edges[:, :1], edges[:, 1:]
    off_ij = ((3 * i + x) * 3 * n + 3 * j + y).reshape(-1)
    off_ji = ((3 * j + x) * 3 * n + 3 * i + y).reshape(-1)
    tperm = (np.arange(len(edges))[:, None] * 9 + (3 * y + x)[None, :]).reshape(-1)
    d = np.arange(n)[:, None]
    diag = ((3 * d + x) * 3 * n + 3 * d + y).reshape(-1)
    return off_ij, off_ji, tperm, diag, np.abs(incidence(n, edges))


def laplacian_from_blocks(W: np.ndarray, edges: np.ndarray, n: int) -> np.ndarray:
    """Dense matrix-weighted Laplacian (..., 3n, 3n) from per-edge blocks W (..., M, 3, 3):
    [L]_ij = -W_k, [L]_ji = -W_k^T for edge k = (i, j), [L]_ii = sum of W_k over the edges at i.

    Vectorized with cached flat scatter indices (no Python loop over edges; this runs every step of the
    simulator). Each pair appears at most once in `edges`, so plain assignment is exact off the diagonal.
    A direct block-by-block transcription is in the unit tests.
    """
    edges = np.ascontiguousarray(np.asarray(edges, dtype=np.int64).reshape(-1, 2))
    W = np.asarray(W, dtype=float)
    batch = W.shape[:-3]
    m = edges.shape[0]
    off_ij, off_ji, tperm, diag, absE = _scatter_plan(n, edges.tobytes())
    Wf = W.reshape(batch + (9 * m,))
    L = np.zeros(batch + (9 * n * n,))
    L[..., off_ij] = -Wf
    L[..., off_ji] = -Wf[..., tperm]
    L[..., diag] = np.matmul(absE, Wf.reshape(batch + (m, 9))).reshape(batch + (9 * n,))
    return L.reshape(batch + (3 * n, 3 * n))


def bearing_laplacian(p: np.ndarray, edges: np.ndarray, n: int | None = None) -> np.ndarray:
    """L_beta(p) = E3 diag(Pi_k) E3^T, dense (..., 3N, 3N)."""
    n = p.shape[-2] if n is None else n
    beta, _ = bearings(p, edges)
    return laplacian_from_blocks(projectors(beta), edges, n)


def neighbor_bearings(p_i: np.ndarray, p_nbrs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-drone form: bearings beta_ij (..., K, 3) and distances (..., K) from p_i (..., 3) to p_j (..., K, 3)."""
    rel = p_nbrs - p_i[..., None, :]
    d = np.linalg.norm(rel, axis=-1)
    return rel / d[..., None], d
