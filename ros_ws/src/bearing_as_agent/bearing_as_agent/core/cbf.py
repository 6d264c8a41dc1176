"""Pairwise control-barrier-function safety filter (Wang, Ames & Egerstedt, T-RO 2017; docs/method.md).

h_ij = |p_i - p_j|^2 - D_s^2 and h_ij' >= -gamma_c h_ij, the responsibility split half-and-half: drone i
alone must satisfy, for every drone j it senses (within r_prox, true relative position r_ij = p_j - p_i),

    2 r_ij^T u_i <= gamma_c h_ij / 2          (one half-space per neighbour; j takes the other half).

Each drone solves its own projection QP  min |u_i - u_nom_i|^2  s.t. A u_i <= b  (3 variables).
Exact solver: the optimum is the projection of u_nom onto the affine set of its active constraints, and
(Caratheodory) some linearly independent active set of size <= 3 gives it. So we enumerate: active sets of
size 1 (only constraints u_nom violates: a single active constraint has a positive multiplier only then,
and a feasible such candidate is optimal since its distance equals a lower bound), then independent pairs
(a feasible pair with non-negative multipliers satisfies KKT, hence is optimal), then triples (the closest
feasible one). All of it is vectorized over the
batch (runs x drones) and only instances where u_nom violates a constraint are touched.
Infeasible (e.g. a pair already closer than D_s, boxed in): least-violating input = minimize the largest
normalized violation s (an LP over (u, s)), then the closest input to u_nom among those with violation <= s;
counted by the `infeasible` flag.
With gamma_c dt <= 1 an explicit Euler step keeps h >= 0: h(p + dt du) >= (1 - gamma_c dt) h.
"""
from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np

from .bearings import einsum3_order_holds


def constraints(rel: np.ndarray, d_safe: float, gamma_c: float):
    """(A (..., K, 3), b (..., K)) of drone i's half-spaces A u_i <= b from rel = p_j - p_i (..., K, 3)."""
    h = np.sum(rel * rel, axis=-1) - d_safe ** 2
    return 2.0 * rel, 0.5 * gamma_c * h


@lru_cache(maxsize=16)
def _combos(K: int, s: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(K), s)), dtype=int).reshape(-1, s)


@lru_cache(maxsize=16)
def _triple_pairs(K: int):
    """For each triple (i, j, l), i < j < l, the indices of the pairs (j, l), (i, l), (i, j) in _combos(K, 2);
    cross(a_l, a_i) = -cross(a_i, a_l)."""
    index = {tuple(c): q for q, c in enumerate(_combos(K, 2).tolist())}
    t = _combos(K, 3).tolist()
    return (np.array([index[(j, l)] for i, j, l in t]), np.array([index[(i, l)] for i, j, l in t]),
            np.array([index[(i, j)] for i, j, l in t]))


def _cross(a, b):
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _feasible(U, A, b, valid, tol):
    """U (B, P, 3) candidates; A (B, K, 3); returns (B, P) feasibility."""
    g = np.einsum("bpx,bkx->bpk", U, A) - b[:, None, :]
    return np.all((g <= tol[:, None, :]) | ~valid[:, None, :], axis=-1)


def _project(u0, A, b, valid, tol, viol):
    """Exact projection of u0 (B,3) onto {A u <= b} for B instances that violate; returns (u, ok)."""
    B, K = valid.shape
    best = np.full(B, np.inf)
    u_best = u0.copy()
    # size 1 on violated constraints: feasible => optimal
    aa = np.sum(A * A, axis=-1)
    aa_safe = np.where(aa > 0, aa, 1.0)
    r = np.einsum("bkx,bx->bk", A, u0) - b
    U1 = u0[:, None, :] - (r / aa_safe)[..., None] * A
    f1 = _feasible(U1, A, b, valid, tol) & viol
    done = f1.any(axis=1)
    if done.any():
        k1 = np.argmax(f1, axis=1)
        u_best[done] = U1[done, k1[done]]
        best[done] = 0.0
    rest = np.nonzero(~done)[0]
    if rest.size and K >= 2:
        # size 2: a feasible candidate with both multipliers >= 0 satisfies KKT, hence is optimal
        u0r, Ar, br, vr, tr = u0[rest], A[rest], b[rest], valid[rest], tol[rest]
        c2 = _combos(K, 2)
        a1, a2 = Ar[:, c2[:, 0]], Ar[:, c2[:, 1]]                       # (Br, P, 3)
        m11, m22, m12 = np.sum(a1 * a1, -1), np.sum(a2 * a2, -1), np.sum(a1 * a2, -1)
        det = m11 * m22 - m12 ** 2
        ok2 = vr[:, c2[:, 0]] & vr[:, c2[:, 1]] & (det > 1e-12 * m11 * m22)
        det_s = np.where(ok2, det, 1.0)
        r1 = np.einsum("bpx,bx->bp", a1, u0r) - br[:, c2[:, 0]]
        r2 = np.einsum("bpx,bx->bp", a2, u0r) - br[:, c2[:, 1]]
        l1 = (m22 * r1 - m12 * r2) / det_s
        l2 = (m11 * r2 - m12 * r1) / det_s
        U2 = u0r[:, None, :] - l1[..., None] * a1 - l2[..., None] * a2
        ok2 = ok2 & (l1 >= 0) & (l2 >= 0) & _feasible(U2, Ar, br, vr, tr)
        d2 = ok2.any(axis=1)
        if d2.any():
            k2 = np.argmax(ok2, axis=1)
            idx = rest[d2]
            u_best[idx] = U2[d2, k2[d2]]
            best[idx] = 0.0
        rest = rest[~d2]
    if rest.size and K >= 3:
        # size 3: the unique point of three independent planes; optimal if its multipliers are >= 0, but
        # we keep the closest feasible candidate (robust to round-off in the multipliers)
        u0r, Ar, br, vr, tr = u0[rest], A[rest], b[rest], valid[rest], tol[rest]
        c3 = _combos(K, 3)
        a1 = Ar[:, c3[:, 0]]
        # the three cross products of every triple, read from the cross products of all pairs (one call)
        c2 = _combos(K, 2)
        Xp = _cross(Ar[:, c2[:, 0]], Ar[:, c2[:, 1]])                  # (Br, P2, 3)
        i23, i31, i12 = _triple_pairs(K)
        x23, x12 = Xp[:, i23], Xp[:, i12]
        x31 = -Xp[:, i31]                                               # pairs are stored as (low, high)
        det3 = np.sum(a1 * x23, -1)
        nrm = np.einsum("bkx,bkx->bk", Ar, Ar)
        scale = np.sqrt(nrm[:, c3[:, 0]] * nrm[:, c3[:, 1]] * nrm[:, c3[:, 2]])
        ok3 = vr[:, c3[:, 0]] & vr[:, c3[:, 1]] & vr[:, c3[:, 2]] & (np.abs(det3) > 1e-9 * scale)
        det3s = np.where(ok3, det3, 1.0)
        U3 = (br[:, c3[:, 0], None] * x23 + br[:, c3[:, 1], None] * x31 + br[:, c3[:, 2], None] * x12) \
            / det3s[..., None]
        ok = ok3 & _feasible(U3, Ar, br, vr, tr)
        dist = np.where(ok, np.sum((U3 - u0r[:, None, :]) ** 2, -1), np.inf)
        kbest = np.argmin(dist, axis=1)
        dmin = dist[np.arange(rest.size), kbest]
        good = np.isfinite(dmin)
        idx = rest[good]
        u_best[idx] = U3[good, kbest[good]]
        best[idx] = dmin[good]
    return u_best, np.isfinite(best)


def warm_up() -> None:
    """Pay the LP solver's first call (scipy's HiGHS: 1-3 s of imports and set-up on a loaded machine, measured
    1.7 s) now, not inside the first infeasible step, where a lockstep simulator's step timeout would expire."""
    from scipy.optimize import linprog

    linprog([1.0], bounds=[(0.0, 1.0)])


def _least_violating(u0, A, b, valid):
    """Smallest uniform relaxation s of the normalized constraints (LP), then the exact projection."""
    # imported here, not at the top: most runs never need the LP, and scipy.optimize costs start-up time
    from scipy.optimize import linprog
    B, K = valid.shape
    out = u0.copy()
    for q in range(B):
        rows = np.nonzero(valid[q])[0]
        nrm = np.linalg.norm(A[q, rows], axis=-1)
        An, bn = A[q, rows] / nrm[:, None], b[q, rows] / nrm
        lp = linprog(c=[0, 0, 0, 1], A_ub=np.hstack([An, -np.ones((len(rows), 1))]), b_ub=bn,
                     bounds=[(None, None)] * 4, method="highs")
        s = lp.x[3] if lp.status == 0 else 0.0
        b_rel = b[q].copy()
        b_rel[rows] = (bn + s + 1e-9 * (1 + abs(s))) * nrm
        tol = 1e-9 * (1.0 + np.abs(b_rel) + np.linalg.norm(A[q], axis=-1) * np.linalg.norm(u0[q]))
        viol = valid[q] & (A[q] @ u0[q] > b_rel + tol)
        u, ok = _project(u0[q:q + 1], A[q:q + 1], b_rel[None], valid[q:q + 1], tol[None], viol[None])
        out[q] = u[0] if ok[0] else (lp.x[:3] if lp.status == 0 else u0[q])
    return out


def solve_halfspace_qp(u0: np.ndarray, A: np.ndarray, b: np.ndarray, valid: np.ndarray | None = None):
    """min |u - u0|^2 s.t. A u <= b (rows where `valid`), batched: u0 (..., 3), A (..., K, 3), b (..., K).
    Returns (u, active, infeasible): active = u0 violated a constraint (u != u0), infeasible = no u satisfies
    all constraints (u is then the least-violating input)."""
    batch = u0.shape[:-1]
    K = A.shape[-2]
    u0f = u0.reshape(-1, 3).astype(float)
    Af = A.reshape(-1, K, 3)
    bf = b.reshape(-1, K)
    vf = np.ones(bf.shape, bool) if valid is None else np.broadcast_to(valid, b.shape).reshape(-1, K)
    aa = np.einsum("bkx,bkx->bk", Af, Af)
    vf = vf & (aa > 0)
    tol = 1e-9 * (1.0 + np.abs(bf) + np.sqrt(aa * np.einsum("bx,bx->b", u0f, u0f)[:, None]))
    viol = vf & (np.einsum("bkx,bx->bk", Af, u0f) > bf + tol)
    active = viol.any(axis=-1)
    u = u0f.copy()
    infeasible = np.zeros(active.shape, bool)
    ia = np.nonzero(active)[0]
    if ia.size:
        ua, ok = _project(u0f[ia], Af[ia], bf[ia], vf[ia], tol[ia], viol[ia])
        u[ia] = ua
        bad = ia[~ok]
        if bad.size:
            infeasible[bad] = True
            u[bad] = _least_violating(u0f[bad], Af[bad], bf[bad], vf[bad])
    return u.reshape(batch + (3,)), active.reshape(batch), infeasible.reshape(batch)


def cbf_filter_i(u_nom_i: np.ndarray, rel: np.ndarray, d_safe: float, gamma_c: float,
                 mask: np.ndarray | None = None):
    """One drone's safety filter (per-drone form for the distributed agent): u_nom_i (..., 3), relative
    positions rel = p_j - p_i (..., K, 3) of the drones it senses (mask (..., K) marks real entries)."""
    A, b = constraints(rel, d_safe, gamma_c)
    return solve_halfspace_qp(u_nom_i, A, b, mask)


def violated_i_fast(u, rel, d_safe, gamma_c) -> bool:
    """Whether u (3 floats) violates one of drone i's half-spaces 2 r^T u <= gamma_c/2 (|r|^2 - D_s^2)
    (constraints) for the relative positions rel (sequences of 3), with solve_halfspace_qp's tolerance
    1e-9 (1 + |b| + |A| |u|): cbf_filter_i is active exactly when this is True.
    Why plain floats: the agent checks this on every control step with a handful of drones in range, where
    numpy's per-call overhead is many times the arithmetic, and only calls cbf_filter_i (rare) when it is True;
    tests/unit/test_core_qp_cbf.py checks it against cbf_filter_i."""
    un = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    ds2 = d_safe * d_safe
    for r in rel:
        r0, r1, r2 = r[0], r[1], r[2]
        rr = r0 * r0 + r1 * r1 + r2 * r2
        bk = 0.5 * gamma_c * (rr - ds2)
        lhs = 2.0 * (r0 * u[0] + r1 * u[1] + r2 * u[2])
        if lhs > bk + 1e-9 * (1.0 + abs(bk) + 2.0 * math.sqrt(rr) * un):
            return True
    return False


# cbf_filter_i_fast answers a triple of active constraints itself up to this many rows. Measured per call with
# drones boxed in (most answers a triple): 6 rows 14 us against the numpy solver's 115 us, 10 rows 115 against
# 282, 12 rows 243 against 353, 14 rows 350 against 383, 16 rows 621 against 465 (C(K, 3) triples).
FAST_TRIPLES_MAX_ROWS = 12


def cbf_filter_i_fast(u, rel, d_safe: float, gamma_c: float):
    """cbf_filter_i(np.array(u), np.array(rel), d_safe, gamma_c) in plain floats when its answer comes from the
    solver's exact stages: no constraint violated, a violated one whose projection satisfies all of them
    (the first such in row order, as _project takes it), else the first independent pair with non-negative
    multipliers whose projection does, else (up to FAST_TRIPLES_MAX_ROWS rows) the closest feasible point of
    three independent planes. Returns (u as 3 floats, active, infeasible), or None when the answer needs the
    least-violating input, or triples of more rows (the caller then runs cbf_filter_i).
    Why: with drones in range the agent filters at most control steps, and the numpy solver's ~60 small
    calls cost many times the arithmetic. The same operations in numpy's order: np.sum over 3 adds x, y, z in
    turn; einsum over 3 adds (x + z) + y (core.bearings.einsum3_order_holds, checked on this machine
    before the fast form is used); tests/unit/test_core_qp_cbf.py compares the two bit for bit."""
    if not einsum3_order_holds():
        return None
    u0, u1, u2 = u
    uu = (u0 * u0 + u2 * u2) + u1 * u1                   # einsum("bx,bx->b", u0, u0)
    ds2 = d_safe ** 2
    half = 0.5 * gamma_c
    rows = []
    aas = []      # |a|^2 in einsum's order ((x + z) + y: the tolerances, the triples' scale)
    sq = []       # |a|^2 in np.sum's order ((x + y) + z: _project's stages 1 and 2)
    violated = []
    for r0, r1, r2 in rel:
        h = (r0 * r0 + r1 * r1) + r2 * r2 - ds2              # constraints(): np.sum(rel * rel, -1) - D_s^2
        a0, a1, a2 = 2.0 * r0, 2.0 * r1, 2.0 * r2
        b = half * h
        aa = (a0 * a0 + a2 * a2) + a1 * a1                   # einsum("bkx,bkx->bk", A, A)
        valid = aa > 0
        tol = 1e-9 * ((1.0 + abs(b)) + math.sqrt(aa * uu))
        Au = (a0 * u0 + a2 * u2) + a1 * u1                   # einsum("bkx,bx->bk", A, u0)
        rows.append((a0, a1, a2, b, valid, tol, Au))
        aas.append(aa)
        sq.append((a0 * a0 + a1 * a1) + a2 * a2)
        violated.append(valid and Au > b + tol)
    if not any(violated):
        return [float(u0), float(u1), float(u2)], False, False
    # _project, size 1: the projection on each violated row, the first feasible one wins
    for (a0, a1, a2, b, valid, tol, Au), v, aa in zip(rows, violated, sq):
        if not v:
            continue
        coef = (Au - b) / (aa if aa > 0 else 1.0)
        x0, x1, x2 = u0 - coef * a0, u1 - coef * a1, u2 - coef * a2
        if _feasible_fast(x0, x1, x2, rows):
            return [x0, x1, x2], True, False
    # size 2: the independent pairs in combinations order, the first with both multipliers >= 0 and feasible
    K = len(rows)
    for i in range(K - 1):
        a0, a1, a2, b1, v1, _, Au1 = rows[i]
        m11 = sq[i]
        r1 = Au1 - b1
        for j in range(i + 1, K):
            c0, c1, c2, b2, v2, _, Au2 = rows[j]
            m22 = sq[j]
            m12 = (a0 * c0 + a1 * c1) + a2 * c2
            det = m11 * m22 - m12 * m12
            if not (v1 and v2 and det > 1e-12 * m11 * m22):
                continue
            r2 = Au2 - b2
            l1 = (m22 * r1 - m12 * r2) / det
            l2 = (m11 * r2 - m12 * r1) / det
            if not (l1 >= 0 and l2 >= 0):
                continue
            x0, x1, x2 = u0 - l1 * a0 - l2 * c0, u1 - l1 * a1 - l2 * c1, u2 - l1 * a2 - l2 * c2
            if _feasible_fast(x0, x1, x2, rows):
                return [x0, x1, x2], True, False
    if K > FAST_TRIPLES_MAX_ROWS:
        return None
    # size 3: the point of each independent triple of planes (combinations order), the closest feasible one;
    # _project's formulas: det3 = a_i . (a_j x a_l) (np.sum: x, y, z in turn), scale = sqrt(|a_i|^2 |a_j|^2
    # |a_l|^2) with einsum's norms (rows' aa), U3 = (b_i (a_j x a_l) + b_j (a_l x a_i) + b_l (a_i x a_j)) / det3,
    # dist = |U3 - u0|^2 (np.sum); argmin keeps the first of equal distances, hence the strict "<"
    best, best_u = math.inf, None
    for i in range(K - 2):
        a0, a1, a2, bi, vi, _, _ = rows[i]
        if not vi:
            continue
        for j in range(i + 1, K - 1):
            c0, c1, c2, bj, vj, _, _ = rows[j]
            if not vj:
                continue
            x12 = (a1 * c2 - a2 * c1, a2 * c0 - a0 * c2, a0 * c1 - a1 * c0)          # a_i x a_j
            for k in range(j + 1, K):
                e0, e1, e2, bk, vk, _, _ = rows[k]
                if not vk:
                    continue
                x23 = (c1 * e2 - c2 * e1, c2 * e0 - c0 * e2, c0 * e1 - c1 * e0)      # a_j x a_l
                x31 = (-(a1 * e2 - a2 * e1), -(a2 * e0 - a0 * e2), -(a0 * e1 - a1 * e0))   # -(a_i x a_l)
                det3 = (a0 * x23[0] + a1 * x23[1]) + a2 * x23[2]
                scale = math.sqrt(aas[i] * aas[j] * aas[k])
                if not abs(det3) > 1e-9 * scale:
                    continue
                y0 = ((bi * x23[0] + bj * x31[0]) + bk * x12[0]) / det3
                y1 = ((bi * x23[1] + bj * x31[1]) + bk * x12[1]) / det3
                y2 = ((bi * x23[2] + bj * x31[2]) + bk * x12[2]) / det3
                d0, d1, d2 = y0 - u0, y1 - u1, y2 - u2
                dist = (d0 * d0 + d1 * d1) + d2 * d2
                if dist < best and _feasible_fast(y0, y1, y2, rows):
                    best, best_u = dist, [y0, y1, y2]
    if best_u is None:
        return None        # no feasible triple: the least-violating input (numpy solver)
    return best_u, True, False


def _feasible_fast(x0, x1, x2, rows) -> bool:
    """_feasible of one candidate u = (x0, x1, x2) against cbf_filter_i_fast's rows (einsum's order)."""
    for c0, c1, c2, cb, cvalid, ctol, _ in rows:
        if cvalid and not ((x0 * c0 + x2 * c2) + x1 * c1 - cb <= ctol):
            return False
    return True


@lru_cache(maxsize=16)
def other_drones(n: int) -> np.ndarray:
    return np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=int)


@lru_cache(maxsize=16)
def _pair_plan(n: int):
    """Tables of the pre-check, per number of drones n (P = n(n-1)/2 pairs (I, J), I < J): IJx (6P,) flat
    indices of [x_I, x_J] per pair into a (3n,) row (one fancy-index gathers both ends for the whole batch);
    SI, SJ (P, n) send a pair to drone I / J; pidx (n, n-1), sgn (n, n-1): drone i's rows in `other_drones(n)`
    order are sgn * (p_J - p_I) of pair pidx."""
    I, J = np.triu_indices(n, 1)
    P = len(I)
    x = np.arange(3)
    IJx = np.concatenate([(3 * I[:, None] + x).reshape(-1), (3 * J[:, None] + x).reshape(-1)])
    SI, SJ = np.zeros((P, n)), np.zeros((P, n))
    SI[np.arange(P), I], SJ[np.arange(P), J] = 1.0, 1.0
    index = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(I, J))}
    oth = other_drones(n)
    pidx = np.array([[index[(min(i, j), max(i, j))] for j in oth[i]] for i in range(n)], dtype=int)
    sgn = np.array([[1.0 if j > i else -1.0 for j in oth[i]] for i in range(n)])
    return IJx, SI, SJ, pidx, sgn


def cbf_filter(u_nom: np.ndarray, p: np.ndarray, d_safe: float, gamma_c: float, r_prox: float):
    """Batched filter for all drones: u_nom, p (..., N, 3) (true positions). Drone i takes a constraint for
    each j with |p_j - p_i| < r_prox. Returns (u, active (..., N), infeasible (..., N)).

    Speed: the constraints are first checked on the N(N-1)/2 unordered pairs for the whole batch (both ends
    of every pair gathered by one flat fancy-index); only the (run, drone) instances
    whose nominal input violates one of its constraints are handed to the exact solver, which re-checks
    with its own tolerance (so the pre-check only has to be conservative; cbf_filter_reference is the plain
    form, tested equal)."""
    n = p.shape[-2]
    batch = p.shape[:-2]
    IJx, SI, SJ, pidx, sgn = _pair_plan(n)
    P = len(IJx) // 6
    pg = p.reshape(-1, 3 * n)[:, IJx].reshape(-1, 2, P, 3)
    Rb = pg.shape[0]
    rel = pg[:, 1] - pg[:, 0]                                       # p_J - p_I per pair
    ug = u_nom.reshape(-1, 3 * n)[:, IJx].reshape(Rb, 2, P, 3)
    m = rel * rel
    dd = m[..., 0] + m[..., 1] + m[..., 2]                          # (sums over an axis of 3 are slow)
    m = rel[:, None] * ug
    s = m[..., 0] + m[..., 1] + m[..., 2]                           # rel.u_I, rel.u_J
    thr = 0.25 * gamma_c * (dd - d_safe ** 2)                       # (gamma_c h / 2) / 2: rows are 2 rel
    near = dd < r_prox ** 2
    # I's row 2 rel.u_I <= 2 thr, J's row -2 rel.u_J <= 2 thr; violated and within r_prox:
    vi = (s[:, 0] > thr) & near
    vj = (s[:, 1] < -thr) & near
    u = np.array(u_nom, dtype=float, copy=True)
    active = np.zeros(batch + (n,), bool)
    infeasible = np.zeros(batch + (n,), bool)
    if not (vi.any() or vj.any()):
        return u, active, infeasible
    cf = (np.matmul(vi.astype(float), SI) + np.matmul(vj.astype(float), SJ)) > 0   # (Rb, N)
    uf = u.reshape(-1, n, 3)
    rr, ii = np.nonzero(cf)
    pk = pidx[ii]                                                   # (B, N-1) pairs of each candidate
    relc = sgn[ii][..., None] * rel[rr[:, None], pk]               # p_j - p_i, other_drones order (exact)
    mask = near[rr[:, None], pk]
    u0 = uf[rr, ii]
    # Most instances violate one constraint and its projection satisfies the others: that is the exact
    # solver's first stage (same formulas, same tolerances as solve_halfspace_qp), done here in a few
    # array operations; the others go through the solver.
    A, b = constraints(relc, d_safe, gamma_c)
    aa = np.einsum("bkx,bkx->bk", A, A)
    valid = mask & (aa > 0)
    tol = 1e-9 * (1.0 + np.abs(b) + np.sqrt(aa * np.einsum("bx,bx->b", u0, u0)[:, None]))
    Au = np.einsum("bkx,bx->bk", A, u0)
    viol = valid & (Au > b + tol)
    nv = viol.sum(axis=-1)
    ar = np.arange(len(rr))
    k = np.argmax(viol, axis=-1)
    r_k = Au[ar, k] - b[ar, k]
    U1 = u0 - (r_k / np.where(valid[ar, k], aa[ar, k], 1.0))[:, None] * A[ar, k]
    g = np.einsum("bkx,bx->bk", A, U1) - b
    ok1 = (nv == 1) & np.all((g <= tol) | ~valid, axis=-1)
    af, ff = active.reshape(-1, n), infeasible.reshape(-1, n)
    uf[rr[ok1], ii[ok1]] = U1[ok1]
    af[rr, ii] = nv > 0
    rest = np.nonzero((nv > 0) & ~ok1)[0]
    if rest.size:
        uc, ac, fc = solve_halfspace_qp(u0[rest], A[rest], b[rest], mask[rest])
        uf[rr[rest], ii[rest]] = uc
        af[rr[rest], ii[rest]], ff[rr[rest], ii[rest]] = ac, fc
    return u, active, infeasible


def cbf_filter_reference(u_nom: np.ndarray, p: np.ndarray, d_safe: float, gamma_c: float, r_prox: float):
    """Plain form of cbf_filter (every drone through the solver); kept to test the fast pre-check."""
    n = p.shape[-2]
    oth = other_drones(n)
    rel = p[..., oth, :] - p[..., :, None, :]                      # (..., N, N-1, 3)
    mask = np.sum(rel * rel, axis=-1) < r_prox ** 2
    return cbf_filter_i(u_nom, rel, d_safe, gamma_c, mask)
