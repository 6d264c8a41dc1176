"""Compiled forms of the lag vehicle's step (core.vehicle.Lag.step) and of its safety filter
(core.vehicle_cbf.vehicle_cbf_filter), used by the batched engine when numba is installed.

Why: on (runs, 7, 3) arrays the numpy forms spend ~100 array operations per step (the exact two-phase step,
twice, the barrier's rows of every pair, the small QP of each active drone), which would more than double the
cost of a step. The loops below do the same formulas per (run, drone): the step, the flown deviation, the
pair rows and the activity test with their tolerances, and the exact small QP of core.cbf.solve_halfspace_qp over
the valid rows in the same order (active sets of size 1, then 2, then 3: the first feasible one of size 1 or
2, the closest feasible triple), and for an infeasible instance core.cbf's least-violating input: its LP
solved exactly by its vertices (_least_violating), then the same projection onto the relaxed rows. (Handing
the infeasible instances to the numpy filter and scipy's LP cost 22 ms of CPU in each step that had one: in
one worker's half of `bench cpu --vehicles`, 2.9 s, all of the lag's extra 2.7 s over the integrator.) The
results agree with the numpy forms to round-off (tests/unit/test_engines_vehicle.py), not bit for bit: numba
and numpy may round exp and the 3-term sums differently, and the LP's optimum is found by another algorithm
(its s agrees with scipy's to 1e-14 on 3343 random infeasible instances; u to 4e-14 on the bench's, but to
3e-11 on 4 of the random ones, where the relaxed projection is so ill-conditioned that one ulp of s moves
the numpy form's own u by 2.7e-11).
"""
from __future__ import annotations

import math

import numpy as np

from bearing_as_agent.core import vehicle_cbf as VCBF
from bearing_as_agent.core.cbf import other_drones

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def _lag_times(e0, e1, e2, tau, am, dt):
    """The lag's step split for the velocity error e: (|e| or 1, the saturated time t1, t2 = dt - t1,
    exp(-t2 / tau), tau (1 - exp(-t2 / tau))), one copy for _lag_step and _deviation."""
    n = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    s = n if n > 0 else 1.0
    t1 = min(max((n - tau * am) / am, 0.0), dt)
    t2 = dt - t1
    decay = math.exp(-t2 / tau)
    return s, t1, t2, decay, tau * (1.0 - decay)


def _lag_step(p, v, u, tau, am, dt, p_out, v_out):
    """Lag.step for (B, 3) arrays, into p_out, v_out."""
    for q in range(p.shape[0]):
        s, t1, t2, decay, g = _lag_times(u[q, 0] - v[q, 0], u[q, 1] - v[q, 1], u[q, 2] - v[q, 2], tau, am, dt)
        for c in range(3):
            eh = (u[q, c] - v[q, c]) / s
            v1 = v[q, c] + (am * t1) * eh
            p1 = p[q, c] + v[q, c] * t1 + (0.5 * am * t1 * t1) * eh
            ec = u[q, c] - v1
            p_out[q, c] = p1 + u[q, c] * t2 - g * ec
            v_out[q, c] = u[q, c] - decay * ec


def _feasible(x, y, z, A, b, tol, K):
    for k in range(K):
        if A[k, 0] * x + A[k, 1] * y + A[k, 2] * z - b[k] > tol[k]:
            return False
    return True


def _project(u0, A, b, K, out, aa, tol, res, viol):
    """core.cbf.solve_halfspace_qp for one instance over K valid rows: returns 0 (u0 feasible), 1 (projected,
    into out) or 2 (infeasible: the caller takes the least-violating input, _least_violating). aa, tol, res,
    viol: scratch of length >= K."""
    uu = u0[0] * u0[0] + u0[1] * u0[1] + u0[2] * u0[2]
    for k in range(K):
        aa[k] = A[k, 0] * A[k, 0] + A[k, 1] * A[k, 1] + A[k, 2] * A[k, 2]
        tol[k] = 1e-9 * (1.0 + abs(b[k]) + math.sqrt(aa[k] * uu))
    return _project_tol(u0, A, b, K, out, aa, tol, res, viol)


def _project_tol(u0, A, b, K, out, aa, tol, res, viol):
    """_project with the squared row norms aa and the tolerances tol given (core.cbf._project)."""
    anyv = False
    for k in range(K):
        res[k] = A[k, 0] * u0[0] + A[k, 1] * u0[1] + A[k, 2] * u0[2] - b[k]
        viol[k] = aa[k] > 0 and res[k] > tol[k]
        anyv = anyv or viol[k]
    if not anyv:
        return 0
    for k in range(K):                       # size 1, on violated rows: the first feasible one is optimal
        if viol[k]:
            f = res[k] / aa[k]
            x, y, z = u0[0] - f * A[k, 0], u0[1] - f * A[k, 1], u0[2] - f * A[k, 2]
            if _feasible(x, y, z, A, b, tol, K):
                out[0], out[1], out[2] = x, y, z
                return 1
    for k1 in range(K):                      # size 2: the first feasible pair with multipliers >= 0
        if not aa[k1] > 0:
            continue
        for k2 in range(k1 + 1, K):
            if not aa[k2] > 0:
                continue
            m11, m22 = aa[k1], aa[k2]
            m12 = A[k1, 0] * A[k2, 0] + A[k1, 1] * A[k2, 1] + A[k1, 2] * A[k2, 2]
            det = m11 * m22 - m12 * m12
            if not det > 1e-12 * m11 * m22:
                continue
            l1 = (m22 * res[k1] - m12 * res[k2]) / det
            l2 = (m11 * res[k2] - m12 * res[k1]) / det
            if l1 < 0 or l2 < 0:
                continue
            x = u0[0] - l1 * A[k1, 0] - l2 * A[k2, 0]
            y = u0[1] - l1 * A[k1, 1] - l2 * A[k2, 1]
            z = u0[2] - l1 * A[k1, 2] - l2 * A[k2, 2]
            if _feasible(x, y, z, A, b, tol, K):
                out[0], out[1], out[2] = x, y, z
                return 1
    best = np.inf                            # size 3: the closest feasible vertex
    for k1 in range(K):
        for k2 in range(k1 + 1, K):
            for k3 in range(k2 + 1, K):
                if not (aa[k1] > 0 and aa[k2] > 0 and aa[k3] > 0):
                    continue
                a1, a2, a3 = A[k1], A[k2], A[k3]
                x23 = (a2[1] * a3[2] - a2[2] * a3[1], a2[2] * a3[0] - a2[0] * a3[2], a2[0] * a3[1] - a2[1] * a3[0])
                x13 = (a1[1] * a3[2] - a1[2] * a3[1], a1[2] * a3[0] - a1[0] * a3[2], a1[0] * a3[1] - a1[1] * a3[0])
                x12 = (a1[1] * a2[2] - a1[2] * a2[1], a1[2] * a2[0] - a1[0] * a2[2], a1[0] * a2[1] - a1[1] * a2[0])
                det3 = a1[0] * x23[0] + a1[1] * x23[1] + a1[2] * x23[2]
                if not abs(det3) > 1e-9 * math.sqrt(aa[k1] * aa[k2] * aa[k3]):
                    continue
                x = (b[k1] * x23[0] - b[k2] * x13[0] + b[k3] * x12[0]) / det3
                y = (b[k1] * x23[1] - b[k2] * x13[1] + b[k3] * x12[1]) / det3
                z = (b[k1] * x23[2] - b[k2] * x13[2] + b[k3] * x12[2]) / det3
                if _feasible(x, y, z, A, b, tol, K):
                    d = (x - u0[0]) ** 2 + (y - u0[1]) ** 2 + (z - u0[2]) ** 2
                    if d < best:
                        best = d
                        out[0], out[1], out[2] = x, y, z
    return 1 if best < np.inf else 2

# The vertex enumeration of _least_violating solves C(K, 4) systems of 4: measured 80 us of CPU at 12 rows (6
# neighbours and the box), 1.7 ms at 24, against ~6 ms for an instance through the numpy filter and scipy's LP;
# a drone with more rows is handed to the numpy filter.
LP_ROWS_MAX = 24


def _solve4(M, x):
    """x = the solution of the 4 x 4 system M[:, :4] x = M[:, 4] (M overwritten) by Gaussian elimination with
    partial pivoting; False when a pivot is below 1e-12 (the rows have norm sqrt 2: the subset spans no vertex)."""
    for c in range(4):
        piv = c
        for r in range(c + 1, 4):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if not abs(M[piv, c]) > 1e-12:
            return False
        if piv != c:
            for q in range(5):
                M[c, q], M[piv, q] = M[piv, q], M[c, q]
        for r in range(c + 1, 4):
            f = M[r, c] / M[c, c]
            for q in range(c, 5):
                M[r, q] -= f * M[c, q]
    for c in range(3, -1, -1):
        acc = M[c, 4]
        for q in range(c + 1, 4):
            acc -= M[c, q] * x[q]
        x[c] = acc / M[c, c]
    return True


def _least_violating(u0, A, b, K, out, aa, tol, res, viol, An, bn, b_rel):
    """core.cbf._least_violating for one infeasible instance over its K rows (the rows with aa > 0 enter):
    the smallest uniform relaxation s of the normalized rows, min s s.t. Ahat_k^T u - s <= bhat_k, then the exact
    projection onto the rows relaxed by s + 1e-9 (1 + |s|) (the LP's vertex u if that fails). Returns False
    when no vertex is found (the caller hands the instance to the numpy filter).

    The LP in (u, s) is solved by its vertices: its feasible set is a polyhedron whose lineality space is
    {0} (the box rows +-e_c bound u for each s), so the optimum is attained at a vertex, the point where 4 rows
    with independent (Ahat_k, -1) are active; every 4-subset is solved and the feasible vertex of least s kept.
    Accuracy: the LP's dual multipliers are >= 0 and sum to 1 (the coefficient of s), so a point that violates
    the rows by at most eps has s >= s* - eps: accepting vertices within eps_k = 1e-12 (1 + |bhat_k| + |x|_inf)
    gives s in [s* - max eps_k, s*] as soon as one subset through the optimal vertex is solved to round-off.
    scipy's HiGHS (the numpy form) returns the same s to 3e-16 on the instances of the bench's lag runs
    (tests/unit/test_engines_vehicle.py checks the filters agree to 1e-12)."""
    n = 0
    for k in range(K):
        if aa[k] > 0:
            nrm = math.sqrt(aa[k])
            An[n, 0], An[n, 1], An[n, 2] = A[k, 0] / nrm, A[k, 1] / nrm, A[k, 2] / nrm
            bn[n] = b[k] / nrm
            n += 1
    # s at u0 bounds s* above: a vertex above it is skipped before its rows are checked
    s_ub = -np.inf
    for k in range(n):
        s_ub = max(s_ub, An[k, 0] * u0[0] + An[k, 1] * u0[1] + An[k, 2] * u0[2] - bn[k])
    M = np.empty((4, 5))
    x = np.empty(4)
    best = np.inf
    bound = s_ub + 1e-9 * (1.0 + abs(s_ub))
    bu0, bu1, bu2 = 0.0, 0.0, 0.0
    for k1 in range(n):
        for k2 in range(k1 + 1, n):
            for k3 in range(k2 + 1, n):
                for k4 in range(k3 + 1, n):
                    M[0, 0], M[0, 1], M[0, 2], M[0, 3], M[0, 4] = An[k1, 0], An[k1, 1], An[k1, 2], -1.0, bn[k1]
                    M[1, 0], M[1, 1], M[1, 2], M[1, 3], M[1, 4] = An[k2, 0], An[k2, 1], An[k2, 2], -1.0, bn[k2]
                    M[2, 0], M[2, 1], M[2, 2], M[2, 3], M[2, 4] = An[k3, 0], An[k3, 1], An[k3, 2], -1.0, bn[k3]
                    M[3, 0], M[3, 1], M[3, 2], M[3, 3], M[3, 4] = An[k4, 0], An[k4, 1], An[k4, 2], -1.0, bn[k4]
                    if not _solve4(M, x) or not (x[3] < best and x[3] <= bound):
                        continue
                    xs = max(abs(x[0]), abs(x[1]), abs(x[2]), abs(x[3]))
                    ok = True
                    for k in range(n):
                        if An[k, 0] * x[0] + An[k, 1] * x[1] + An[k, 2] * x[2] - x[3] - bn[k] > \
                                1e-12 * (1.0 + abs(bn[k]) + xs):
                            ok = False
                            break
                    if ok:
                        best = x[3]
                        bu0, bu1, bu2 = x[0], x[1], x[2]
    if not best < np.inf:
        return False
    s = best
    uu = u0[0] * u0[0] + u0[1] * u0[1] + u0[2] * u0[2]
    n = 0
    for k in range(K):
        b_rel[k] = b[k]
        if aa[k] > 0:
            nrm = math.sqrt(aa[k])
            b_rel[k] = (bn[n] + s + 1e-9 * (1.0 + abs(s))) * nrm
            n += 1
        tol[k] = 1e-9 * (1.0 + abs(b_rel[k]) + math.sqrt(aa[k]) * math.sqrt(uu))
    status = _project_tol(u0, A, b_rel, K, out, aa, tol, res, viol)
    if status == 0:                          # u0 itself least violating (measure zero)
        out[0], out[1], out[2] = u0[0], u0[1], u0[2]
    elif status == 2:                        # the relaxed rows hold the vertex, so not reached but by round-off
        out[0], out[1], out[2] = bu0, bu1, bu2
    return True


def _phi(x, a_b, k):
    """core.vehicle_cbf.phi for one number."""
    return min(math.sqrt(2.0 * a_b * max(x, 0.0)), k * x)


def _deviation(v0, v1, v2, w0, w1, w2, tau, am, dt):
    """_lag_step of one drone from p = 0 at velocity v under the command w: the flown (p, v) as 6 numbers, by
    the same operations in the same order (so the filter's flown deviation is the one _lag_step gives)."""
    e0, e1, e2 = w0 - v0, w1 - v1, w2 - v2
    s, t1, t2, decay, g = _lag_times(e0, e1, e2, tau, am, dt)
    ramp, half = am * t1, 0.5 * am * t1 * t1
    ec0 = w0 - (v0 + ramp * (e0 / s))
    ec1 = w1 - (v1 + ramp * (e1 / s))
    ec2 = w2 - (v2 + ramp * (e2 / s))
    return ((0.0 + v0 * t1 + half * (e0 / s)) + w0 * t2 - g * ec0,
            (0.0 + v1 * t1 + half * (e1 / s)) + w1 * t2 - g * ec1,
            (0.0 + v2 * t1 + half * (e2 / s)) + w2 * t2 - g * ec2,
            w0 - decay * ec0, w1 - decay * ec1, w2 - decay * ec2)


def _filter(u_nom, p, v, d_safe, k, r_prox, tau, am, dt, a_b, a1, a2, decay, hw, u, active, infeasible, rest):
    """vehicle_cbf_filter per (run, drone); rest marks the infeasible instances left to numpy (more than
    LP_ROWS_MAX rows, or no LP vertex found: not met so far).

    Each pair's share is computed once, from the drone of lower index i (r = p_j - p_i, w = v_j - v_i), and
    stored for j negated, G_ji = -G_ij, rhat0_ji = -rhat0_ij, beta_ji = beta_ij: the same numbers bit for bit as
    j's own computation, because every operation on the way is exactly odd or even under r, w -> -r, -w in
    IEEE arithmetic (a - b = -(b - a), (-a) b = -(a b), sums of negated terms are negated sums; the norms, h,
    phi, s, E and beta see only products of two negated terms)."""
    R, n, _ = p.shape
    r2 = r_prox * r_prox
    A = np.empty((n + 5, 3))
    b = np.empty(n + 5)
    aa, tol, res, b_rel, bn = np.empty(n + 5), np.empty(n + 5), np.empty(n + 5), np.empty(n + 5), np.empty(n + 5)
    viol = np.empty(n + 5, dtype=np.bool_)
    An = np.empty((n + 5, 3))
    dev = np.empty((n, 6))                   # each drone's flown deviation (dp, dv) under its nominal command
    pg = np.empty((n, n, 3))                 # pair (i, j): G, rhat0, beta of drone i's share; near: |r| < r_prox
    ph = np.empty((n, n, 3))
    pb = np.empty((n, n))
    near = np.zeros((n, n), dtype=np.bool_)
    u0 = np.empty(3)
    out = np.empty(3)
    rho_r, rho_w = am * dt * dt, 2.0 * am * dt
    c21 = a2 / a1
    for r in range(R):
        for i in range(n):
            vi0, vi1, vi2 = v[r, i, 0], v[r, i, 1], v[r, i, 2]
            f0, f1, f2, f3, f4, f5 = _deviation(vi0, vi1, vi2, u_nom[r, i, 0], u_nom[r, i, 1], u_nom[r, i, 2],
                                                tau, am, dt)
            dev[i, 0], dev[i, 1], dev[i, 2] = f0 - dt * vi0, f1 - dt * vi1, f2 - dt * vi2
            dev[i, 3], dev[i, 4], dev[i, 5] = f3 - vi0, f4 - vi1, f5 - vi2
        for i in range(n):
            for j in range(i + 1, n):
                rx, ry, rz = p[r, j, 0] - p[r, i, 0], p[r, j, 1] - p[r, i, 1], p[r, j, 2] - p[r, i, 2]
                dd = rx * rx + ry * ry + rz * rz
                near[i, j] = near[j, i] = dd < r2
                if not dd < r2:
                    continue
                wx, wy, wz = v[r, j, 0] - v[r, i, 0], v[r, j, 1] - v[r, i, 1], v[r, j, 2] - v[r, i, 2]
                d = math.sqrt(dd)
                ds = d if d > 0 else 1.0
                h = _phi(d - d_safe, a_b, k) + (rx * wx + ry * wy + rz * wz) / ds
                qx, qy, qz = rx + dt * wx, ry + dt * wy, rz + dt * wz
                d0 = math.sqrt(qx * qx + qy * qy + qz * qz)
                hx, hy, hz = qx / d0, qy / d0, qz / d0
                x0 = d0 - d_safe
                f0, fp, fm = _phi(x0, a_b, k), _phi(x0 + rho_r, a_b, k), _phi(x0 - rho_r, a_b, k)
                s = (fp - fm) / (2.0 * rho_r)
                wr = hx * wx + hy * wy + hz * wz
                gx, gy, gz = s * hx + (wx - hx * wr) / d0, s * hy + (wy - hy * wr) / d0, s * hz + (wz - hz * wr) / d0
                nw = math.sqrt(wx * wx + wy * wy + wz * wz)
                E = 0.5 * (2.0 * f0 - fp - fm) + 2.0 * rho_r * rho_w / d0 + 1.5 * nw * rho_r * rho_r / (d0 - rho_r) ** 2
                pb[i, j] = pb[j, i] = 0.5 * (f0 + wr - E - decay * h)
                pg[i, j, 0], pg[i, j, 1], pg[i, j, 2] = gx, gy, gz
                ph[i, j, 0], ph[i, j, 1], ph[i, j, 2] = hx, hy, hz
                pg[j, i, 0], pg[j, i, 1], pg[j, i, 2] = -gx, -gy, -gz
                ph[j, i, 0], ph[j, i, 1], ph[j, i, 2] = -hx, -hy, -hz
        for i in range(n):
            u0[0], u0[1], u0[2] = u_nom[r, i, 0], u_nom[r, i, 1], u_nom[r, i, 2]
            vi0, vi1, vi2 = v[r, i, 0], v[r, i, 1], v[r, i, 2]
            u[r, i, 0], u[r, i, 1], u[r, i, 2] = u0[0], u0[1], u0[2]
            active[r, i] = False
            infeasible[r, i] = False
            rest[r, i] = False
            dp0, dp1, dp2, dv0, dv1, dv2 = dev[i, 0], dev[i, 1], dev[i, 2], dev[i, 3], dev[i, 4], dev[i, 5]
            K = 0
            hit = False
            for j in range(n):
                if j == i or not near[i, j]:
                    continue
                gx, gy, gz = pg[i, j, 0], pg[i, j, 1], pg[i, j, 2]
                hx, hy, hz = ph[i, j, 0], ph[i, j, 1], ph[i, j, 2]
                beta = pb[i, j]
                g = (gx * dp0 + hx * dv0) + (gy * dp1 + hy * dv1) + (gz * dp2 + hz * dv2) - beta
                if g > 1e-12 * (1.0 + abs(beta)):
                    hit = True
                ax, ay, az = hx + c21 * gx, hy + c21 * gy, hz + c21 * gz
                A[K, 0], A[K, 1], A[K, 2] = ax, ay, az
                b[K] = (ax * vi0 + ay * vi1 + az * vi2) + beta / a1
                K += 1
            if not hit:
                continue
            active[r, i] = True
            vi = v[r, i]
            for c3 in range(3):              # the box |u - v|_inf <= hw, after the pair rows
                A[K + c3, 0], A[K + c3, 1], A[K + c3, 2] = 0.0, 0.0, 0.0
                A[K + c3, c3] = 1.0
                b[K + c3] = vi[c3] + hw
                A[K + 3 + c3, 0], A[K + 3 + c3, 1], A[K + 3 + c3, 2] = 0.0, 0.0, 0.0
                A[K + 3 + c3, c3] = -1.0
                b[K + 3 + c3] = hw - vi[c3]
            status = _project(u0, A, b, K + 6, out, aa, tol, res, viol)
            if status == 2:
                infeasible[r, i] = True
                if K + 6 > LP_ROWS_MAX or not _least_violating(u0, A, b, K + 6, out, aa, tol, res, viol, An, bn,
                                                              b_rel):
                    rest[r, i] = True
                    continue
            if status != 0:
                u[r, i, 0], u[r, i, 1], u[r, i, 2] = out[0], out[1], out[2]


# The helpers the kernels call must be compiled themselves: on first use the module's names are rebound to
# their compiled forms (numba resolves a kernel's callees among its globals when it compiles it).
_HELPERS = {"_lag_times": _lag_times, "_lag_step": _lag_step, "_deviation": _deviation, "_feasible": _feasible, "_project_tol": _project_tol,
            "_project": _project, "_solve4": _solve4, "_least_violating": _least_violating, "_phi": _phi}


def _kernel(fn):
    """The compiled `fn` (its helpers compiled first), or None without numba."""
    if not available():
        return None
    g = globals()
    for name, py in _HELPERS.items():
        g[name] = compiled(py)
    return g[fn.__name__] if fn.__name__ in _HELPERS else compiled(fn)


def lag_step(model, p, v, u, dt: float):
    """Lag.step (p, v, u (..., 3)) compiled; the numpy form without numba."""
    kernel = _kernel(_HELPERS["_lag_step"])
    if kernel is None:
        return model.step(p, v, u, dt)
    shape = p.shape
    pf = np.ascontiguousarray(p, dtype=float).reshape(-1, 3)
    vf = np.ascontiguousarray(v, dtype=float).reshape(-1, 3)
    uf = np.ascontiguousarray(u, dtype=float).reshape(-1, 3)
    p_out, v_out = np.empty_like(pf), np.empty_like(vf)
    kernel(pf, vf, uf, model.tau, model.a_max, float(dt), p_out, v_out)
    return p_out.reshape(shape), v_out.reshape(shape)


def lag_filter(model, u_nom, p, v, d_safe: float, gamma_c: float, r_prox: float, dt: float):
    """Same contract as core.vehicle_cbf.vehicle_cbf_filter for the Lag, p, v, u_nom (R, N, 3)."""
    kernel = _kernel(_filter)
    if kernel is None:
        return VCBF.vehicle_cbf_filter(model, u_nom, p, v, d_safe, gamma_c, r_prox, dt)
    _, a_b = VCBF.braking_budget(model, dt)
    a1, a2 = VCBF.step_gains(model.tau, dt)
    uf = np.ascontiguousarray(u_nom, dtype=float)
    pf = np.ascontiguousarray(p, dtype=float)
    vf = np.ascontiguousarray(v, dtype=float)
    u = np.empty_like(uf)
    active = np.empty(uf.shape[:2], dtype=np.bool_)
    infeasible = np.empty(uf.shape[:2], dtype=np.bool_)
    rest = np.empty(uf.shape[:2], dtype=np.bool_)
    kernel(uf, pf, vf, float(d_safe), float(gamma_c), float(r_prox), model.tau, model.a_max, float(dt), a_b, a1, a2,
           math.exp(-gamma_c * dt), VCBF.box_half_width(model), u, active, infeasible, rest)
    if rest.any():                           # no LP vertex found: the numpy filter's least-violating input
        rr, ii = np.nonzero(rest)
        oth = other_drones(pf.shape[1])[ii]
        rel = pf[rr[:, None], oth] - pf[rr, ii][:, None, :]
        rel_v = vf[rr[:, None], oth] - vf[rr, ii][:, None, :]
        mask = np.sum(rel * rel, axis=-1) < r_prox ** 2
        uc, ac, fc = VCBF.lag_filter_i(model, uf[rr, ii], vf[rr, ii], rel, rel_v, d_safe, gamma_c, dt, mask)
        u[rr, ii], active[rr, ii], infeasible[rr, ii] = uc, ac, fc
    return u, active, infeasible


def warm_up() -> None:
    if available():
        from bearing_as_agent.core.vehicle import Lag
        p = np.array([[[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.0, 0.4, 0.0]]])
        v = np.array([[[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]])
        try:
            lag = Lag()
            lag_filter(lag, -v, p, v, 0.3, 10.0, 2.0, 0.01)
            lag_step(lag, p, v, -v, 0.01)
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
