"""Compiled terms of the AS law (28) in the batched engine: the tied cluster's products S_k beta_k, tr S_k
(core.active_sensing.cluster_products, for clusters of one or two vectors), the gradient's per-edge terms q_k,
(2/d) tr S_k (core.active_sensing.edge_terms; the sums over the edges stay core's), and per drone
the direction c_i of the gradient (core.active_sensing.direction) and the QP's pieces H^-1 a_i, num_i, den_i
(core.qp_clf.as_terms), in one loop over the drones; the sums over the drones, the multiplier and the input stay
core.qp_clf's (as_input_from_terms).

Why: edge_terms, direction and as_terms are about twenty-five small numpy calls per step (einsums, a where, the closed-form
H^-1), whose fixed cost per call is what a single run's step pays.

Exact: every number is the numpy form's, bit for bit (tests/unit/test_engines_kernels.py): elementwise operations
in the same order, the sum over x, y, z of np.sum as ((x + y) + z), and numpy's einsum over x, y, z as
(x x' + z z') + y y' (kernels/edges.py). The cluster products follow their three einsums: w_k^a . beta_k is
(x x' + z z') + y y' for one vector and x x' + y y' + z z' in order for two (numpy picks another inner loop),
S_k beta_k sums over the vectors in order, and tr S_k over x, then the vectors, of (w w) weight. Without numba
the numpy forms run.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import active_sensing as AS
from bearing_as_agent.core import qp_clf as QP

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def _terms(g, scale, a, b, grad_eps, k, eta, c, Ha, num, den):
    for r in range(g.shape[0]):
        for i in range(g.shape[1]):
            g0, g1, g2 = g[r, i, 0], g[r, i, 1], g[r, i, 2]
            norm = np.sqrt((g0 * g0 + g2 * g2) + g1 * g1)                      # direction
            if norm > grad_eps * scale[r, i] and norm > 0.0:
                c0, c1, c2 = g0 / norm, g1 / norm, g2 / norm
            else:
                c0, c1, c2 = 0.0, 0.0, 0.0
            c[r, i, 0], c[r, i, 1], c[r, i, 2] = c0, c1, c2
            a0, a1, a2 = a[r, i, 0], a[r, i, 1], a[r, i, 2]
            ca = (c0 * a0 + c1 * a1) + c2 * a2                                # hinv_apply: np.sum(c * x)
            x0, x1, x2 = ca * c0, ca * c1, ca * c2
            h0, h1, h2 = x0 + (a0 - x0) / eta, x1 + (a1 - x1) / eta, x2 + (a2 - x2) / eta
            Ha[r, i, 0], Ha[r, i, 1], Ha[r, i, 2] = h0, h1, h2
            num[r, i] = k * ((a0 * c0 + a2 * c2) + a1 * c1) + b[r, i]           # as_terms' einsums
            den[r, i] = (a0 * h0 + a2 * h2) + a1 * h1


def _edge_terms(Sb, trS, beta, d_hat, d_min, ew, weighted, q, t):
    for r in range(Sb.shape[0]):
        for k in range(Sb.shape[1]):
            d = d_hat[r, k]
            inv = 2.0 / (d if (d >= d_min or d != d) else d_min)                # np.maximum(d_hat, d_min)
            if weighted:
                inv = inv * ew[r, k]
            b0, b1, b2 = beta[r, k, 0], beta[r, k, 1], beta[r, k, 2]
            s0, s1, s2 = Sb[r, k, 0], Sb[r, k, 1], Sb[r, k, 2]
            bs = (b0 * s0 + b2 * s2) + b1 * s1                                  # the einsum's order
            q[r, k, 0] = (s0 - b0 * bs) * inv
            q[r, k, 1] = (s1 - b1 * bs) * inv
            q[r, k, 2] = (s2 - b2 * bs) * inv
            t[r, k] = trS[r, k] * inv


def _products(V, weights, beta, edges, Sb, trS, proj):
    R, M, K = proj.shape
    for r in range(R):
        for k in range(M):
            i, j = edges[k, 0], edges[k, 1]
            b0, b1, b2 = beta[r, k, 0], beta[r, k, 1], beta[r, k, 2]
            s0 = s1 = s2 = t = 0.0
            for a in range(K):
                w0 = V[r, j, 0, a] - V[r, i, 0, a]                          # w_k^a = V_j^a - V_i^a
                w1 = V[r, j, 1, a] - V[r, i, 1, a]
                w2 = V[r, j, 2, a] - V[r, i, 2, a]
                if K == 1:                                                  # the einsums' orders (module doc)
                    pr = 0.0 + ((w0 * b0 + w2 * b2) + w1 * b1)
                else:
                    pr = ((0.0 + w0 * b0) + w1 * b1) + w2 * b2
                proj[r, k, a] = pr
                pw = pr * weights[r, a]
                s0 += w0 * pw
                s1 += w1 * pw
                s2 += w2 * pw
            for a in range(K):                                              # tr S_k: x outer, a inner
                t += (V[r, j, 0, a] - V[r, i, 0, a]) * (V[r, j, 0, a] - V[r, i, 0, a]) * weights[r, a]
            for a in range(K):
                t += (V[r, j, 1, a] - V[r, i, 1, a]) * (V[r, j, 1, a] - V[r, i, 1, a]) * weights[r, a]
            for a in range(K):
                t += (V[r, j, 2, a] - V[r, i, 2, a]) * (V[r, j, 2, a] - V[r, i, 2, a]) * weights[r, a]
            Sb[r, k, 0], Sb[r, k, 1], Sb[r, k, 2] = s0, s1, s2
            trS[r, k] = t


def cluster_products(V: np.ndarray, weights: np.ndarray, beta: np.ndarray, edges: np.ndarray):
    """core.active_sensing.cluster_products for a batch V (R, N, 3, K), weights (R, K), beta (R, M, 3), in one
    compiled loop for clusters of K = 1 or 2 vectors (the sizes of nearly every step); larger clusters, whose
    einsum orders differ again, take the numpy form."""
    kernel = compiled(_products) if available() else None
    if (kernel is None or V.ndim != 4 or V.shape[-1] > 2
            or any(x.dtype != np.float64 for x in (V, weights, beta))):
        return AS.cluster_products(V, weights, beta, edges)
    R, K, M = V.shape[0], V.shape[-1], len(edges)
    Sb, trS, proj = np.empty((R, M, 3)), np.empty((R, M)), np.empty((R, M, K))
    kernel(np.ascontiguousarray(V), np.ascontiguousarray(weights), np.ascontiguousarray(beta),
           np.ascontiguousarray(edges, dtype=np.int64), Sb, trS, proj)
    return Sb, trS, proj


def edge_terms(Sb: np.ndarray, trS: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, d_min: float,
               edge_weight: np.ndarray | None):
    """core.active_sensing.edge_terms for a batch (R, M, 3): (q (R, M, 3), t (R, M))."""
    kernel = compiled(_edge_terms) if available() else None
    if kernel is None or Sb.ndim != 3 or any(x.dtype != np.float64 for x in (Sb, trS, beta, d_hat)):
        return AS.edge_terms(Sb, trS, beta, d_hat, d_min, edge_weight)
    q, t = np.empty(Sb.shape), np.empty(Sb.shape[:2])
    weighted = edge_weight is not None
    kernel(Sb, trS, beta, d_hat, float(d_min), edge_weight if weighted else np.zeros((1, 1)), weighted, q, t)
    return q, t


def as_input(g: np.ndarray, scale: np.ndarray, a: np.ndarray, b: np.ndarray, grad_eps: float, k: float,
             eta: float):
    """(u, lam) = core.qp_clf.as_input(a, b, core.active_sensing.direction(g, scale, grad_eps), k, eta) for a
    batch g, a (R, N, 3), scale, b (R, N)."""
    kernel = compiled(_terms) if available() else None
    if kernel is None or g.ndim != 3 or any(x.dtype != np.float64 for x in (g, scale, a, b)):
        return as_input_numpy(g, scale, a, b, grad_eps, k, eta)
    c, Ha = np.empty(g.shape), np.empty(g.shape)
    num, den = np.empty(g.shape[:2]), np.empty(g.shape[:2])
    kernel(g, scale, a, b, float(grad_eps), float(k), float(eta), c, Ha, num, den)
    return QP.as_input_from_terms(c, Ha, num, den, k)


def as_input_numpy(g, scale, a, b, grad_eps, k, eta):
    """The plain forms of as_input."""
    return QP.as_input(a, b, AS.direction(g, scale, grad_eps), k, eta)


def warm_up() -> None:
    """Compile (or load from numba's cache) before worker processes fork."""
    if available():
        try:
            x = np.ones((1, 2, 3))
            as_input(x, np.ones((1, 2)), x, np.ones((1, 2)), 1e-3, 1.0, 0.5)
            edge_terms(x, np.ones((1, 2)), x, np.ones((1, 2)), 0.1, None)
            edge_terms(x, np.ones((1, 2)), x, np.ones((1, 2)), 0.1, np.ones((1, 2)))
            cluster_products(np.ones((1, 2, 3, 1)), np.ones((1, 1)), x[:, :1], np.array([[0, 1]]))
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
