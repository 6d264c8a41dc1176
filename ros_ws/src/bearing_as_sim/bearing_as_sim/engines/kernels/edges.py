"""Compiled per-edge quantities of one step of the batched engine (BatchSim.measure and the observer's projection,
BatchSim.integrate): the core formulas (core.bearings.bearings, core.bearings.edge_vectors, the squared norms of
core.qp_clf.formation_terms_from_edges, the projection Pi_k z_k of core.observer) in one loop over the edges.

Why: each of those is a handful of small numpy calls (two gathers and a subtraction per edge-vector array, an
einsum, a square root, a division), and at one run per batch their fixed cost per call, not the arithmetic, is
what a step pays; over a batch one loop also saves the passes over the (R, M, 3) temporaries.

Exact: every number is the numpy form's, bit for bit (tests/unit/test_engines_kernels.py). The gathers, the
differences, the square roots and the divisions are single IEEE operations. The one reduction, numpy's einsum
"...x,...x->..." over x, y, z, sums the products as (x x' + z z') + y y' (its SIMD loop adds the lanes pairwise),
so the kernels do exactly that; `dot3_numpy` is the einsum itself, and the test holds the two to equality.
Without numba the numpy forms run.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import bearings as B

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def dot3_numpy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a . b over the last axis (of length 3), as the core formulas take it: numpy's einsum."""
    return np.einsum("...x,...x->...", a, b)


def _measure(p, p_hat, ii, jj, z_task, beta, d, z_hat, z_err, sq, d_hat):
    # p, p_hat (R, N, 3); edges (ii[k], jj[k]); z_task (M, 3) the desired edge vectors; outputs per (run, edge)
    for r in range(p.shape[0]):
        for k in range(ii.shape[0]):
            i, j = ii[k], jj[k]
            x = p[r, j, 0] - p[r, i, 0]
            y = p[r, j, 1] - p[r, i, 1]
            z = p[r, j, 2] - p[r, i, 2]
            dist = np.sqrt((x * x + z * z) + y * y)   # einsum's order (module docstring)
            d[r, k] = dist
            beta[r, k, 0] = x / dist
            beta[r, k, 1] = y / dist
            beta[r, k, 2] = z / dist
            hx = p_hat[r, j, 0] - p_hat[r, i, 0]
            hy = p_hat[r, j, 1] - p_hat[r, i, 1]
            hz = p_hat[r, j, 2] - p_hat[r, i, 2]
            z_hat[r, k, 0] = hx
            z_hat[r, k, 1] = hy
            z_hat[r, k, 2] = hz
            d_hat[r, k] = np.sqrt((hx * hx + hz * hz) + hy * hy)
            ex = hx - z_task[k, 0]
            ey = hy - z_task[k, 1]
            ez = hz - z_task[k, 2]
            z_err[r, k, 0] = ex
            z_err[r, k, 1] = ey
            z_err[r, k, 2] = ez
            sq[r, k] = (ex * ex + ez * ez) + ey * ey


def _project(z, beta, w, weighted, out):
    # out = Pi_k z_k = z - beta (beta . z), times the edge weight w (R, M) when weighted
    for r in range(z.shape[0]):
        for k in range(z.shape[1]):
            s = (beta[r, k, 0] * z[r, k, 0] + beta[r, k, 2] * z[r, k, 2]) + beta[r, k, 1] * z[r, k, 1]
            for x in range(3):
                v = z[r, k, x] - beta[r, k, x] * s
                out[r, k, x] = v * w[r, k] if weighted else v


def measure(p: np.ndarray, p_hat: np.ndarray, edges: np.ndarray, z_task: np.ndarray):
    """(beta, d) = core.bearings.bearings(p, edges), z_hat = edge_vectors(p_hat, edges), z_err = z_hat - z_task,
    sq = |z_err|^2 (formation_terms_from_edges' einsum) and d_hat = |z_hat| (its square root), for a batch
    p, p_hat (R, N, 3) and desired edge vectors z_task (M, 3)."""
    kernel = compiled(_measure) if available() else None
    if kernel is None or p.dtype != np.float64 or p_hat.dtype != np.float64 or np.ndim(z_task) != 2:
        return measure_numpy(p, p_hat, edges, z_task)
    R, M = p.shape[0], len(edges)
    beta, z_hat, z_err = np.empty((R, M, 3)), np.empty((R, M, 3)), np.empty((R, M, 3))
    d, sq, d_hat = np.empty((R, M)), np.empty((R, M)), np.empty((R, M))
    e = np.asarray(edges, dtype=np.int64)
    kernel(p, p_hat, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1]),
           np.ascontiguousarray(z_task, dtype=float), beta, d, z_hat, z_err, sq, d_hat)
    return beta, d, z_hat, z_err, sq, d_hat


def measure_numpy(p, p_hat, edges, z_task):
    """The plain forms of measure."""
    beta, d = B.bearings(p, edges)
    z_hat = B.edge_vectors(p_hat, edges)
    z_err = z_hat - z_task
    return beta, d, z_hat, z_err, dot3_numpy(z_err, z_err), np.sqrt(dot3_numpy(z_hat, z_hat))


def project(z: np.ndarray, beta: np.ndarray, edge_weight: np.ndarray | None) -> np.ndarray:
    """Pi_k z_k (R, M, 3) = z - beta (beta . z), times edge_weight (R, M) when given (core.observer's projection)."""
    kernel = compiled(_project) if available() else None
    if kernel is None or z.dtype != np.float64 or beta.dtype != np.float64 or z.ndim != 3:
        return project_numpy(z, beta, edge_weight)
    out = np.empty(z.shape)
    weighted = edge_weight is not None
    w = np.broadcast_to(edge_weight, z.shape[:2]) if weighted else np.zeros((1, 1))
    kernel(z, beta, w, weighted, out)
    return out


def project_numpy(z, beta, edge_weight):
    """The plain form of project (core.observer.observer_rate_from_edges' first line)."""
    from bearing_as_agent.core.observer import project_edges
    return project_edges(z, beta, edge_weight)


def warm_up() -> None:
    """Compile (or load from numba's cache) before worker processes fork."""
    if available():
        try:
            p = np.arange(6.0).reshape(1, 2, 3)
            e = np.array([[0, 1]])
            beta, _, z_hat, _, _, _ = measure(p, p + 1.0, e, np.zeros((1, 3)))
            project(z_hat, beta, None)
            project(z_hat, beta, np.ones((1, 1)))
        except Exception as ex:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(ex)
