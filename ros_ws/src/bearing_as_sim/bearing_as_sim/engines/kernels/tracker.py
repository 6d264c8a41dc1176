"""Compiled form of one EigenTracker step (engines/tracker.py), used when numba is installed.

Why compiled: the step is, per run, an 18 x 18 LU solve with 5 right-hand sides, a 5 x 5 Cholesky and a
5 x 5 symmetric eigenproblem. In numpy each of those is a batched LAPACK call whose cost is per-matrix
overhead (about 6 us for the solve, 4.5 us for a 5 x 5 eigh), not arithmetic; the compiled loops take
7.5 us per run for the whole step against 14.5 us (measured on 75 runs: 0.56 ms against 1.09 ms). Same algorithm as EigenTracker._iterate (shifted inverse
iteration, Cholesky QR, Rayleigh-Ritz), run by run, so a run's numbers never depend on its batch.
The 5 x 5 eigenproblem is solved by cyclic Jacobi (accurate to round-off, and robust for the tied and
nearly tied eigenvalues the tie handling is about). tests/unit/test_engines_kernels.py checks it against
the numpy form.
"""
from __future__ import annotations

import numpy as np

from bearing_as_sim.engines.kernels.jit import available, compiled, disable

_JACOBI_SWEEPS = 30


def _iterate_runs(G, X, sigma, w_out, V_out, ok):
    R, K, b = X.shape
    A = np.empty((K, K))
    Y = np.empty((K, b))
    Lc = np.empty((b, b))
    GQ = np.empty((K, b))
    C = np.empty((b, b))
    Z = np.empty((b, b))
    dg = np.empty(b)
    for r in range(R):
        ok[r] = True
        # A = G - sigma I, LU with partial pivoting applied to Y = X
        for i in range(K):
            for j in range(K):
                A[i, j] = G[r, i, j]
            A[i, i] -= sigma[r]
            for j in range(b):
                Y[i, j] = X[r, i, j]
        for c in range(K):
            piv = c
            big = abs(A[c, c])
            for i in range(c + 1, K):
                if abs(A[i, c]) > big:
                    big = abs(A[i, c])
                    piv = i
            if big == 0.0:
                ok[r] = False
                break
            if piv != c:
                for j in range(K):
                    t = A[c, j]
                    A[c, j] = A[piv, j]
                    A[piv, j] = t
                for j in range(b):
                    t = Y[c, j]
                    Y[c, j] = Y[piv, j]
                    Y[piv, j] = t
            for i in range(c + 1, K):
                f = A[i, c] / A[c, c]
                if f != 0.0:
                    for j in range(c + 1, K):
                        A[i, j] -= f * A[c, j]
                    for j in range(b):
                        Y[i, j] -= f * Y[c, j]
        if not ok[r]:
            continue
        for c in range(K - 1, -1, -1):
            for j in range(b):
                s = Y[c, j]
                for k in range(c + 1, K):
                    s -= A[c, k] * Y[k, j]
                Y[c, j] = s / A[c, c]
        # Cholesky QR: Y^T Y = L L^T, Q = Y L^-T (rows of Q solve L q = y)
        for i in range(b):
            for j in range(i + 1):
                s = 0.0
                for k in range(K):
                    s += Y[k, i] * Y[k, j]
                for k in range(j):
                    s -= Lc[i, k] * Lc[j, k]
                if i == j:
                    if s <= 0.0:
                        ok[r] = False
                        break
                    Lc[i, i] = np.sqrt(s)
                else:
                    Lc[i, j] = s / Lc[j, j]
            if not ok[r]:
                break
        if not ok[r]:
            continue
        for k in range(K):
            for i in range(b):
                s = Y[k, i]
                for j in range(i):
                    s -= Lc[i, j] * Y[k, j]
                Y[k, i] = s / Lc[i, i]
        # Rayleigh-Ritz matrix C = Q^T G Q, symmetrized
        for i in range(K):
            for j in range(b):
                s = 0.0
                for k in range(K):
                    s += G[r, i, k] * Y[k, j]
                GQ[i, j] = s
        for i in range(b):
            for j in range(b):
                s = 0.0
                for k in range(K):
                    s += Y[k, i] * GQ[k, j]
                C[i, j] = s
        for i in range(b):
            for j in range(i + 1, b):
                s = 0.5 * (C[i, j] + C[j, i])
                C[i, j] = s
                C[j, i] = s
        # cyclic Jacobi on C: C -> Z^T C Z diagonal
        for i in range(b):
            for j in range(b):
                Z[i, j] = 1.0 if i == j else 0.0
        for _ in range(_JACOBI_SWEEPS):
            off = 0.0
            diag = 0.0
            for i in range(b):
                diag += C[i, i] * C[i, i]
                for j in range(i + 1, b):
                    off += C[i, j] * C[i, j]
            if off <= 1e-32 * diag:
                break
            for p in range(b - 1):
                for q in range(p + 1, b):
                    apq = C[p, q]
                    if apq == 0.0:
                        continue
                    theta = (C[q, q] - C[p, p]) / (2.0 * apq)
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                    cs = 1.0 / np.sqrt(t * t + 1.0)
                    sn = t * cs
                    for k in range(b):
                        ckp = C[k, p]
                        ckq = C[k, q]
                        C[k, p] = cs * ckp - sn * ckq
                        C[k, q] = sn * ckp + cs * ckq
                    for k in range(b):
                        cpk = C[p, k]
                        cqk = C[q, k]
                        C[p, k] = cs * cpk - sn * cqk
                        C[q, k] = sn * cpk + cs * cqk
                    for k in range(b):
                        zkp = Z[k, p]
                        zkq = Z[k, q]
                        Z[k, p] = cs * zkp - sn * zkq
                        Z[k, q] = sn * zkp + cs * zkq
        # ascending order, then V = Q Z
        for i in range(b):
            dg[i] = C[i, i]
        order = np.argsort(dg)
        for jj in range(b):
            j = order[jj]
            w_out[r, jj] = C[j, j]
            for i in range(K):
                s = 0.0
                for k in range(b):
                    s += Y[i, k] * Z[k, j]
                V_out[r, i, jj] = s




def iterate(G: np.ndarray, X: np.ndarray, sigma: np.ndarray):
    """One tracker step for all runs: G (R, K, K) deflated Gramians, X (R, K, b) last Ritz vectors, sigma (R,)
    shifts. Returns (w (R, b) ascending, V (R, K, b), ok (R,) bool: False where the solve or the Cholesky
    broke down, whose rows are then meaningless)."""
    R, K, b = X.shape
    w = np.empty((R, b))
    V = np.empty((R, K, b))
    ok = np.empty(R, dtype=np.bool_)
    kernel = compiled(_iterate_runs)
    if kernel is None:
        raise RuntimeError("tracker_kernel.iterate needs numba (EigenTracker falls back to numpy without it)")
    kernel(np.ascontiguousarray(G, dtype=float), np.ascontiguousarray(X, dtype=float),
           np.ascontiguousarray(sigma, dtype=float), w, V, ok)
    return w, V, ok


def warm_up() -> None:
    """Compile (or load from numba's cache) before worker processes fork, so they share the machine code."""
    if available():
        G = np.eye(6)[None] * np.arange(1.0, 7.0)[None, :, None]
        try:
            iterate(G, np.eye(6)[None, :, :3].copy(), np.array([0.5]))
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
