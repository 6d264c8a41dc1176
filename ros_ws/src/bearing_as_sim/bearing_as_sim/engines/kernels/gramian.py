"""Compiled Gramian input of one step, dt Pi(beta) masked by the 0/1 edge mask (BatchSim.rates without the
sensing model), used by the centralized simulator when numba is installed.

Why: the numpy form is four passes over an (R, M, 3, 3) array (outer product, two scalings, the masked
identity), each a temporary of a few hundred kB for the paper's batch; one compiled loop writes each number
once. Every number is the numpy form's, bit for bit: the same operations in the same order,
((beta_a beta_b) (-dt)) ew + dt (delta_ab ew), and (beta_a beta_b) (-dt) + dt delta_ab without a mask
(tests/unit/test_engines_kernels.py). And the tie mask of the tracked eigenvalues with its count (tie_cluster:
core.gramian.tie_mask's five numpy calls and a sum, every AS step), and the deflated Gramian's axes interleaved
(assemble_deflated: numbers moved, not computed, so they are core's).
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import gramian as GR

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def dt_pi_numpy(beta: np.ndarray, dt: float, ew: np.ndarray | None) -> np.ndarray:
    """dt (I3 - beta beta^T) per edge, times the edge mask ew (..., M) when given: the plain formula."""
    bb = beta[..., :, None] * beta[..., None, :]
    bb *= -dt
    if ew is None:
        bb += dt * np.eye(3)
    else:
        bb *= ew[..., None, None]
        bb += dt * (np.eye(3) * ew[..., None, None])
    return bb


def _dt_pi(beta, dt, ew, masked, out):
    # beta (B, 3) rows of every (run, edge), ew (B,) (unused unless masked), out (B, 3, 3)
    ndt = -dt
    for q in range(beta.shape[0]):
        e = ew[q] if masked else 1.0
        for a in range(3):
            for b in range(3):
                v = beta[q, a] * beta[q, b] * ndt
                if masked:
                    out[q, a, b] = v * e + dt * ((1.0 if a == b else 0.0) * e)
                else:
                    out[q, a, b] = v + dt * (1.0 if a == b else 0.0)


def dt_pi(beta: np.ndarray, dt: float, ew: np.ndarray | None) -> np.ndarray:
    """dt_pi_numpy's numbers from one compiled loop (the numpy form without numba)."""
    kernel = compiled(_dt_pi) if beta.dtype == np.float64 else None
    if kernel is None:
        return dt_pi_numpy(beta, dt, ew)
    lead = beta.shape[:-1]
    flat = np.ascontiguousarray(beta).reshape(-1, 3)
    out = np.empty(lead + (3, 3))
    masked = ew is not None
    w = np.ascontiguousarray(np.broadcast_to(ew, lead), dtype=float).reshape(-1) if masked else np.zeros(1)
    kernel(flat, float(dt), w, masked, out.reshape(-1, 3, 3))
    return out


def _interleave(Kx, out):
    # Kx (B, 3, 3, k, k) axes (x, y, a, b); out (B, 3k, 3k)
    k = Kx.shape[-1]
    for q in range(Kx.shape[0]):
        for a in range(k):
            for x in range(3):
                for b in range(k):
                    for y in range(3):
                        out[q, 3 * a + x, 3 * b + y] = Kx[q, x, y, a, b]


def assemble_deflated(W: np.ndarray, edges: np.ndarray, n: int) -> np.ndarray:
    """core.gramian.assemble_deflated: its products (core.gramian.deflated_products), their axes interleaved in
    one compiled loop (numpy's copy of the moved axes, whose inner runs are 3 numbers long, cost more than the
    products); only numbers are moved, so they are core's."""
    Kx = GR.deflated_products(W, edges, n)
    kernel = compiled(_interleave) if Kx.dtype == np.float64 else None
    if kernel is None:
        return GR.assemble_deflated(W, edges, n)
    lead, k = Kx.shape[:-4], n - 1
    out = np.empty(lead + (3 * k, 3 * k))
    kernel(np.ascontiguousarray(Kx).reshape((-1, 3, 3, k, k)), out.reshape((-1, 3 * k, 3 * k)))
    return out


def _tie(w, tie_tol, eps, mask, size):
    for r in range(w.shape[0]):
        lam4 = w[r, 0]
        a = abs(lam4)
        thr = tie_tol * (a if (a >= eps or a != a) else eps)        # np.maximum(|lambda4|, eps)
        count = 0
        for j in range(w.shape[1]):
            m = (w[r, j] - lam4) <= thr
            mask[r, j] = m
            count += m
        size[r] = count


def tie_cluster(w: np.ndarray, tie_tol: float, eps: float = 1e-12):
    """(core.gramian.tie_mask(w, tie_tol, eps), its count per run) of w (R, K), in one compiled loop: the same
    elementwise operations, so the same mask (tests/unit/test_engines_kernels.py)."""
    kernel = compiled(_tie) if w.dtype == np.float64 and w.ndim == 2 else None
    if kernel is None:
        return tie_cluster_numpy(w, tie_tol, eps)
    mask, size = np.empty(w.shape, dtype=np.bool_), np.empty(w.shape[0], dtype=np.int64)
    kernel(w, float(tie_tol), float(eps), mask, size)
    return mask, size


def tie_cluster_numpy(w, tie_tol, eps: float = 1e-12):
    """The plain form of tie_cluster."""
    mask = GR.tie_mask(w, tie_tol, eps)
    return mask, mask.sum(axis=-1)


def warm_up() -> None:
    """Compile (or load from numba's cache) before worker processes fork."""
    if available():
        try:
            dt_pi(np.ones((1, 1, 3)), 0.01, None)
            tie_cluster(np.ones((1, 3)), 1e-3)
            assemble_deflated(np.ones((1, 1, 3, 3)), np.array([[0, 1]]), 2)
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
