"""Compiled sensing weights and their derivatives (core.sensing.directed_weight_grads and directed_weights),
used by the centralized simulator when numba is installed.

Why: in a sensor sweep the numpy forms spend ~40 array operations per step on the weights of both directions
of every edge (two per measurement: the true geometry for the Gramian, the estimated one for the gradient),
a few thousand numbers each. One compiled loop per measurement does them with the same formulas, and skips
the cosines where a measurement is outside both ramps (most of them), where the ramps are exactly 0 or 1.
tests/unit/test_engines_kernels.py checks both against core.sensing.
"""
from __future__ import annotations

import math

import numpy as np

from bearing_as_agent.core import sensing as SEN
from bearing_as_agent.core.sensing import RANGE_RAMP_START

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def _weights(beta, d, psi, edges, rs, lo, hi, omni, grads, w, q, r):
    # One measurement per (run, edge, direction): direction 0 is i -> j (bearing beta_k, heading psi_i),
    # direction 1 is j -> i (bearing -beta_k, heading psi_j); camera fields per run. Both ramps are
    # core.sensing.ramp written out (numba calls no Python helper): exactly (0, 0) at and below the band,
    # (1, 0) at and above it.
    R, M = d.shape
    N = psi.shape[1]
    cos_psi, sin_psi = np.empty(N), np.empty(N)   # one cosine and sine per drone, not per measurement
    for run in range(R):
        for i in range(N):
            cos_psi[i], sin_psi[i] = math.cos(psi[run, i]), math.sin(psi[run, i])
        for k in range(M):
            dk = d[run, k]
            sr, dsr = 1.0, 0.0
            if rs[run] > 0.0:
                a0, a1 = RANGE_RAMP_START * rs[run], rs[run]
                if dk >= a1:
                    sr = 0.0
                elif dk > a0:
                    t = (dk - a0) / (a1 - a0)
                    sr = 1.0 - 0.5 * (1.0 - math.cos(math.pi * t))
                    dsr = -(0.5 * math.pi / (a1 - a0) * math.sin(math.pi * t))
            for side in range(2):
                sign = 1.0 if side == 0 else -1.0
                bx, by, bz = sign * beta[run, k, 0], sign * beta[run, k, 1], sign * beta[run, k, 2]
                cs, sn = cos_psi[edges[k, side]], sin_psi[edges[k, side]]
                c = cs * bx + sn * by                       # a(psi) . b
                sf, dsf = 1.0, 0.0
                if not omni[run]:
                    if c <= lo[run]:
                        sf = 0.0
                    elif c < hi[run]:
                        t = (c - lo[run]) / (hi[run] - lo[run])
                        sf = 0.5 * (1.0 - math.cos(math.pi * t))
                        dsf = 0.5 * math.pi / (hi[run] - lo[run]) * math.sin(math.pi * t)
                w[side, run, k] = sr * sf
                if grads:
                    f1, f2 = dsr * sf, sr * dsf / dk
                    q[side, run, k, 0] = -f1 * bx - f2 * (cs - bx * c)
                    q[side, run, k, 1] = -f1 * by - f2 * (sn - by * c)
                    q[side, run, k, 2] = -f1 * bz - f2 * (0.0 - bz * c)
                    r[side, run, k] = sr * dsf * (cs * by - sn * bx)


def _per_run(field, batch):
    return np.ascontiguousarray(np.broadcast_to(np.asarray(field, dtype=float), batch + (1,)).reshape(-1))


def _run(beta, d, psi, edges, camera, grads):
    kernel = compiled(_weights)
    d = np.asarray(d, dtype=float)
    batch, M = d.shape[:-1], d.shape[-1]
    lo, hi, omni = SEN.fov_bands(camera.fov, camera.delta)   # one camera or one per run alike
    R = int(np.prod(batch))
    w = np.empty((2, R, M))
    q = np.empty((2, R, M, 3)) if grads else np.empty((2, 1, 1, 3))
    r = np.empty((2, R, M)) if grads else np.empty((2, 1, 1))
    kernel(np.ascontiguousarray(beta, dtype=float).reshape(R, M, 3), np.ascontiguousarray(d).reshape(R, M),
           np.ascontiguousarray(psi, dtype=float).reshape(R, -1), np.ascontiguousarray(edges, dtype=np.int64),
           _per_run(camera.sensing_range, batch), _per_run(lo, batch), _per_run(hi, batch),
           np.ascontiguousarray(_per_run(omni, batch) > 0.5), grads, w, q, r)
    if not grads:
        return w.reshape((2,) + batch + (M,)), None, None
    return w.reshape((2,) + batch + (M,)), q.reshape((2,) + batch + (M, 3)), r.reshape((2,) + batch + (M,))


def directed_weight_grads(beta, d, psi, edges, camera: SEN.Camera):
    """Same contract as core.sensing.directed_weight_grads: (w_ij, q_ij, r_ij, w_ji, q_ji, r_ji)."""
    if compiled(_weights) is None:
        return SEN.directed_weight_grads(beta, d, psi, edges, camera)
    w, q, r = _run(beta, d, psi, edges, camera, True)
    return w[0], q[0], r[0], w[1], q[1], r[1]


def directed_weights(beta, d, psi, edges, camera: SEN.Camera):
    """Same contract as core.sensing.directed_weights: (w_ij, w_ji)."""
    if compiled(_weights) is None:
        return SEN.directed_weights(beta, d, psi, edges, camera)
    w, _, _ = _run(beta, d, psi, edges, camera, False)
    return w[0], w[1]


def warm_up() -> None:
    if available():
        beta = np.array([[[1.0, 0.0, 0.0]]])
        try:
            directed_weight_grads(beta, np.array([[1.0]]), np.zeros((1, 2)), np.array([[0, 1]]),
                                  SEN.Camera(120.0, 5.0))
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
