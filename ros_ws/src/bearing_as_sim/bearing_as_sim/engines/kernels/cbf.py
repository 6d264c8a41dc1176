"""Compiled first stage of the batched CBF filter (core.cbf.cbf_filter), used when numba is installed.

Why: in the simulator, the numpy filter spends ~20 array operations per step on the pair pre-check and the
one-constraint projection, for a few thousand numbers each. Compiled loops over (run, drone) do the exact
check of every constraint and the one-constraint projection directly (same formulas and tolerances as
core.cbf.solve_halfspace_qp); instances that need more than one active constraint, or are infeasible, are
handed to that numpy solver, unchanged. tests/unit/test_core_qp_cbf.py checks it against
cbf_filter_reference.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import cbf as CBF

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def _first_stage(u_nom, p, d_safe, gamma_c, r_prox, u, active, rest):
    R, n, _ = p.shape
    r2 = r_prox * r_prox
    ds2 = d_safe * d_safe
    A = np.empty((n, 3))
    b = np.empty(n)
    aa = np.empty(n)
    tol = np.empty(n)
    valid = np.empty(n, dtype=np.bool_)
    for r in range(R):
        for i in range(n):
            u0x, u0y, u0z = u_nom[r, i, 0], u_nom[r, i, 1], u_nom[r, i, 2]
            u[r, i, 0], u[r, i, 1], u[r, i, 2] = u0x, u0y, u0z
            active[r, i] = False
            rest[r, i] = False
            uu = u0x * u0x + u0y * u0y + u0z * u0z
            nv = 0
            kv = -1
            for j in range(n):
                valid[j] = False
                if j == i:
                    continue
                rx = p[r, j, 0] - p[r, i, 0]
                ry = p[r, j, 1] - p[r, i, 1]
                rz = p[r, j, 2] - p[r, i, 2]
                dd = rx * rx + ry * ry + rz * rz
                if not dd < r2:
                    continue
                A[j, 0], A[j, 1], A[j, 2] = 2.0 * rx, 2.0 * ry, 2.0 * rz
                b[j] = 0.5 * gamma_c * (dd - ds2)
                aa[j] = A[j, 0] * A[j, 0] + A[j, 1] * A[j, 1] + A[j, 2] * A[j, 2]
                if not aa[j] > 0.0:
                    continue
                valid[j] = True
                tol[j] = 1e-9 * (1.0 + abs(b[j]) + np.sqrt(aa[j] * uu))
                if A[j, 0] * u0x + A[j, 1] * u0y + A[j, 2] * u0z > b[j] + tol[j]:
                    nv += 1
                    if kv < 0:
                        kv = j
            if nv == 0:
                continue
            active[r, i] = True
            if nv > 1:
                rest[r, i] = True
                continue
            # one violated constraint: its projection is optimal if it satisfies the others
            rk = A[kv, 0] * u0x + A[kv, 1] * u0y + A[kv, 2] * u0z - b[kv]
            f = rk / aa[kv]
            x = u0x - f * A[kv, 0]
            y = u0y - f * A[kv, 1]
            z = u0z - f * A[kv, 2]
            feasible = True
            for j in range(n):
                if valid[j] and A[j, 0] * x + A[j, 1] * y + A[j, 2] * z - b[j] > tol[j]:
                    feasible = False
                    break
            if feasible:
                u[r, i, 0], u[r, i, 1], u[r, i, 2] = x, y, z
            else:
                rest[r, i] = True




def cbf_filter(u_nom: np.ndarray, p: np.ndarray, d_safe: float, gamma_c: float, r_prox: float):
    """Same contract as core.cbf.cbf_filter: u_nom, p (..., N, 3). Returns (u, active (..., N),
    infeasible (..., N))."""
    kernel = compiled(_first_stage)
    if kernel is None:
        return CBF.cbf_filter(u_nom, p, d_safe, gamma_c, r_prox)
    batch, n = p.shape[:-2], p.shape[-2]
    pf = np.ascontiguousarray(p, dtype=float).reshape(-1, n, 3)
    uf = np.ascontiguousarray(u_nom, dtype=float).reshape(-1, n, 3)
    u = np.empty_like(uf)
    active = np.empty(uf.shape[:2], dtype=np.bool_)
    rest = np.empty(uf.shape[:2], dtype=np.bool_)
    kernel(uf, pf, float(d_safe), float(gamma_c), float(r_prox), u, active, rest)
    infeasible = np.zeros(uf.shape[:2], dtype=np.bool_)
    rr, ii = np.nonzero(rest)
    if rr.size:
        oth = CBF.other_drones(n)[ii]                                          # (B, N-1) the other drones
        rel = pf[rr[:, None], oth] - pf[rr, ii][:, None, :]
        mask = np.sum(rel * rel, axis=-1) < r_prox ** 2
        A, b = CBF.constraints(rel, d_safe, gamma_c)
        uc, ac, fc = CBF.solve_halfspace_qp(uf[rr, ii], A, b, mask)
        u[rr, ii], active[rr, ii], infeasible[rr, ii] = uc, ac, fc
    return u.reshape(batch + (n, 3)), active.reshape(batch + (n,)), infeasible.reshape(batch + (n,))


def _count(active, infeasible, active_steps, infeasible_count):
    for r in range(active.shape[0]):
        hit = False
        k = 0
        for i in range(active.shape[1]):
            hit = hit or active[r, i]
            k += infeasible[r, i]
        active_steps[r] += hit
        infeasible_count[r] += k


def count_steps(active: np.ndarray, infeasible: np.ndarray, active_steps: np.ndarray,
                infeasible_count: np.ndarray) -> None:
    """active_steps += active.any(axis=-1), infeasible_count += infeasible.sum(axis=-1) in place, for the
    filter's (R, N) flags: the engine's counters, in one compiled loop (two numpy reductions cost more than
    the filter at one run; integer counts, so the same numbers)."""
    kernel = compiled(_count) if available() else None
    if kernel is None or active.ndim != 2:
        count_steps_numpy(active, infeasible, active_steps, infeasible_count)
        return
    kernel(active, infeasible, active_steps, infeasible_count)


def count_steps_numpy(active, infeasible, active_steps, infeasible_count) -> None:
    """The plain form of count_steps."""
    active_steps += active.any(axis=-1)
    infeasible_count += infeasible.sum(axis=-1)


def warm_up() -> None:
    if available():
        p = np.array([[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]])
        try:
            _, a, f = cbf_filter(np.ones_like(p), p, 0.3, 10.0, 2.0)
            count_steps(a, f, np.zeros(1), np.zeros(1, dtype=np.int64))
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
