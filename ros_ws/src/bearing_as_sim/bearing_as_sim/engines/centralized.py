"""Batched centralized simulator (issue 3): exact global quantities, many runs advanced at once.

Arrays have a leading run axis. Runs of different graphs and methods can share one batch
(`simulate_many`): the batch then works on the union of the graphs' edges, and a per-run 0/1 edge mask
removes the edges a run's graph does not have (absent edges keep W = 0 exactly, so G, the observer and the
formation terms are those of the run's own graph).

One explicit-Euler step of length dt from the state (p, p_hat, W) at t_k, in this order:
  1. true bearings beta, distances d of the graph edges from p; measured bearings = beta, or with
     `bearing_noise` > 0: normalize(beta + sigma * Pi_beta xi), xi ~ N(0, I3) (about sigma rad per axis);
  2. rates that use the measurements: observer L_beta(measured) p_hat (8), Gramian W' = -rho W + Pi (9);
  3. AS runs only: lambda4 and the tied cluster of G(t_k) (exact eigh, or the fast tracker below);
  4. u_nom: AS (28) with c_i from the tie-averaged gradient (estimated distances), or CLF-only, both from
     the estimates p_hat;
  5. optional saturation |u_i| <= u_max (u_max > 0);
  6. CBF filter on the *true* relative positions of drones within r_prox (core.cbf);
  7. record (when due): lambda4, lambda5 of G(t_k) (AS: as in 3; CLF: exact), errors at t_k, max_i |u_i(t_k)|;
  8. integrate: p += dt u, p_hat += dt (u - k_e L_beta p_hat), W += dt W'   (all from the t_k values).
Step 7 is also evaluated at t = T (with the input the state at T would get), so `t` includes 0 and T.

Fast eigen tracking (exact=False). G is 3N x 3N per run and changes by O(dt) per step; an exact eigh per
step per AS run is the cost that matters. Every eigen-solve works on Gd = Q^T G Q (3N-3 square, assembled
straight from the edge blocks, gramian.assemble_deflated), so the translations never enter. Per AS run we
keep a block X of b orthonormal Ritz vectors of Gd (default b = 5) and, each step, do one shifted inverse
iteration Y = (Gd - sigma I)^-1 X, sigma = 0.99 * (last step's lambda4), with the *current* Gd (an LU
solve), then a Rayleigh-Ritz step of the current Gd on span(Y) (Cholesky-orthonormalized, one b x b
eigenproblem). With numba installed this step runs compiled (tracker_kernel: the same algorithm run by run,
about 1.9x faster than numpy's batched LAPACK calls, whose cost at these sizes is per-matrix overhead), and so
does the first stage of the CBF filter (cbf_kernel); `compiled=False` or BEARING_AS_NUMBA=0 keeps numpy.
(A cheaper variant with a stale pseudo-inverse as preconditioner was 1e4 times less accurate: the low
eigenvectors of G turn by ~1e-2 rad per step, since dt |L_beta| is not small against the gaps of G.)
Exact eigh is done every `refresh` steps (100), for any run whose tied cluster would not fit the block
(size >= b - 1), and for runs whose block did not end at a 1 % gap at the last exact solve. At recording
steps the AS runs' lambda4, lambda5 are the tracked ones.
Stated tolerance (tests/unit/test_engines_centralized.py): per step lambda4, lambda5 within 1e-5 relative and
the tie-cluster projector within 1e-3 of eigh; final metrics agree in distribution (see README, "Centralized simulator":
the AS law is discontinuous, so no path, not even the exact one under round-off, is reproducible
trajectory by trajectory over long horizons). CLF-only runs need no spectrum to act: it is computed (exact
eigvalsh of Gd) only when recording.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from bearing_as_agent.core import active_sensing as AS
from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import cbf as CBF
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core import observer as OBS
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import batch_initial_conditions, circle_formation

from bearing_as_sim.engines.contract import check_job, record_steps, resolve_record_every
from bearing_as_sim.engines.kernels import cbf as CK
from bearing_as_sim.engines.kernels import tracker as TK
from bearing_as_sim.engines.noise import BearingNoise

DEFAULT_BLOCK = 5
DEFAULT_REFRESH = 100   # steps between exact solves of every AS run
DEFAULT_SHIFT = 0.99
DEFAULT_ITERS = 1
DEFAULT_BLOCK_GAP = 0.01   # relative gap required after the block's last eigenvalue



# --------------------------------------------------------------------------------------------------
# eigen tracking

class EigenTracker:
    """Smallest `block` eigenpairs of Gd = Q^T G Q (G with the translations deflated,
    gramian.assemble_deflated) for a batch of AS runs, tracked in time by one shifted inverse iteration +
    Rayleigh-Ritz per step (warm start: last step's Ritz vectors). Vectors are in the 3N-3 coordinates of
    Gd; lift them with gramian.translation_complement(n)."""

    def __init__(self, n: int, block: int = DEFAULT_BLOCK, refresh: int = DEFAULT_REFRESH, exact: bool = False,
                 shift: float = DEFAULT_SHIFT, iters: int = DEFAULT_ITERS, compiled: bool | None = None):
        if block < 3:
            raise ParamError(f"eigen block must be at least 3, got {block}")
        self.n, self.b, self.refresh, self.exact = n, min(block, 3 * n - 3), max(1, refresh), exact
        self.shift, self.iters = shift, max(1, iters)
        self.block_gap = DEFAULT_BLOCK_GAP
        # compiled: the same step in numba (tracker_kernel), ~1.9x faster; None = whenever numba is installed
        self.compiled = TK.available() if compiled is None else bool(compiled) and TK.available()
        self.sticky = None   # (R,) runs that must be solved exactly at the next step
        self.theta4 = None   # (R,) lambda4 of the last step (exact or Ritz)
        self.X = None        # (R, 3N-3, b) Ritz vectors of Gd, orthonormal
        self.exact_count = 0
        self.fallbacks = 0

    def _exact(self, G, idx=None):
        w, V = np.linalg.eigh(G)
        # a block is only trackable if it ends at a gap: otherwise the eigenvector just outside it is as
        # close to lambda4 as those inside, and the next steps would miss it (e.g. the six-fold tie of
        # G(0) on a cycle). Such runs stay on the exact solve until the gap opens.
        b = self.b
        sticky = (w[:, b] - w[:, b - 1]) <= self.block_gap * np.abs(w[:, b - 1]) if w.shape[-1] > b \
            else np.ones(w.shape[0], bool)
        if idx is None:
            self.X = V[..., :b].copy()
            self.sticky = sticky
            self.theta4 = w[:, 0].copy()
        else:
            self.X[idx] = V[..., :b]
            self.sticky[idx] = sticky
            self.theta4[idx] = w[:, 0]
        self.exact_count += G.shape[0]
        return w, V

    def update(self, G: np.ndarray, step: int, force_exact: bool = False):
        """G: Gd (R, 3N-3, 3N-3). Returns (w (R, K), V (R, 3N-3, K)) ascending; K = 3N-3 after an exact
        solve, else b."""
        if self.exact or force_exact or self.X is None or step % self.refresh == 0:
            return self._exact(G)
        for _ in range(self.iters):
            w, X = self._iterate(G, self.X)
            if w is None:  # pragma: no cover - Y lost rank: start over exactly
                self.fallbacks += 1
                return self._exact(G)
            self.X = X
        return w, self.X

    def _iterate(self, G, X):
        # Shift just below lambda4: sigma = shift * (lambda4 of the last step's Ritz values); lambda4 moves
        # by O(dt) per step, so this is as good as the current Rayleigh quotient and saves a product.
        # (Gd - sigma I) Y = X amplifies the eigenvectors nearest lambda4 by (lambda_j - sigma)/(lambda4 - sigma).
        sigma = self.shift * self.theta4
        if self.compiled:
            w, V, ok = TK.iterate(G, X, sigma)
            if not ok.all():  # pragma: no cover - Y lost rank
                return None, None
            self.theta4 = w[:, 0].copy()
            return w, V
        A = G.copy()
        A.reshape(A.shape[0], -1)[:, :: G.shape[-1] + 1] -= sigma[:, None]
        try:
            Y = np.linalg.solve(A, X)
            # orthonormal basis of span(Y) by Cholesky QR: Q = Y L^-T with Y^T Y = L L^T
            Lt = np.swapaxes(np.linalg.inv(np.linalg.cholesky(np.matmul(np.swapaxes(Y, -1, -2), Y))), -1, -2)
        except np.linalg.LinAlgError:  # pragma: no cover
            return None, None
        Qb = np.matmul(Y, Lt)
        C = np.matmul(np.swapaxes(Qb, -1, -2), np.matmul(G, Qb))           # Rayleigh-Ritz matrix
        w, Z = np.linalg.eigh((C + np.swapaxes(C, -1, -2)) * 0.5)
        self.theta4 = w[:, 0].copy()
        return w, np.matmul(Qb, Z)

    def needs_exact(self, w: np.ndarray, tie_tol: float, mask: np.ndarray | None = None) -> np.ndarray:
        """Runs to solve exactly at this step: the tied cluster does not fit the block with a margin
        (size >= b - 1), or the block did not end at a gap at the last exact solve."""
        if w.shape[-1] > self.b:
            return np.zeros(w.shape[0], bool)
        mask = GR.tie_mask(w, tie_tol) if mask is None else mask
        return (mask.sum(axis=-1) >= self.b - 1) | self.sticky


# --------------------------------------------------------------------------------------------------
# the simulator

@dataclass
class _Job:
    graph: Graph
    method: str
    seeds: list



def simulate(graph: Graph, params: Params, seeds, method: str, record_every: int | None = None,
             exact: bool = False, progress=None, workers: int = 1, **options) -> dict:
    """Simulate len(seeds) runs of `method` ('as' | 'clf') on `graph`; run r starts from
    core.scenario.initial_conditions(seeds[r], params). Returns the DESIGN.md result dict.
    `exact=True`: exact eigh of G every step (reference path). `progress`: callable(k) called with the
    number of steps just completed. `workers` > 1 splits the runs over processes.
    Options: `block`, `refresh` (fast eigen tracking), `compiled` (False: the numpy forms of the tracker
    step and of the CBF filter even when numba is installed)."""
    return simulate_many([(graph, method, seeds)], params, record_every, exact, progress, workers, **options)[0]


def simulate_many(jobs, params: Params, record_every: int | None = None, exact: bool = False,
                  progress=None, workers: int = 1, **options) -> list[dict]:
    """Several (graph, method, seeds) jobs advanced together in one batch (or split over `workers`
    processes, each a batch with a balanced share of AS and CLF runs). Returns one result dict per job."""
    params.validate()
    jobs = [_Job(g, m, [int(s) for s in seeds]) for g, m, seeds in jobs]
    for j in jobs:
        check_job(j.graph, params, j.method, j.seeds)
    if len({j.graph.n for j in jobs}) != 1:
        raise ParamError("all jobs of one batch must have the same number of drones")
    record_every = resolve_record_every(params, record_every)
    runs = [(ji, r) for ji, j in enumerate(jobs) for r in range(len(j.seeds))]
    workers = max(1, min(int(workers), len(runs)))
    if options.get("compiled") is not False:
        TK.warm_up()   # compile (or load numba's cache) once, before the workers fork
        CK.warm_up()
    if workers == 1:
        out = _simulate_runs(jobs, runs, params, record_every, exact, progress, options)
    else:
        out = _parallel(jobs, runs, params, record_every, exact, progress, options, workers)
    return _split_results(jobs, runs, out)


def _parallel(jobs, runs, params, record_every, exact, progress, options, workers):
    import concurrent.futures as cf
    import multiprocessing as mp
    # Balance: AS runs are the expensive ones, so deal AS and CLF runs round-robin to the workers.
    order = sorted(range(len(runs)), key=lambda q: (jobs[runs[q][0]].method != "as", q))
    parts = [order[w::workers] for w in range(workers)]
    # fork where available: no `if __name__ == "__main__"` guard needed in user scripts, no re-import cost
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    mgr = ctx.Manager() if progress is not None else None
    queue = mgr.Queue() if mgr is not None else None
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futs = [ex.submit(_worker, jobs, [runs[q] for q in part], params, record_every, exact, queue, options)
                for part in parts]
        while queue is not None and not all(f.done() for f in futs):
            try:
                progress(queue.get(timeout=0.2) / workers)
            except Exception:
                pass
        results = [f.result() for f in futs]
    if mgr is not None:
        while not queue.empty():
            progress(queue.get() / workers)
        mgr.shutdown()
    # reassemble in run order
    out = {}
    for part, res in zip(parts, results):
        for key, val in res.items():
            if key == "t" or np.ndim(val) == 0:
                out[key] = val
                continue
            if key not in out:
                out[key] = np.zeros((len(runs),) + np.shape(val)[1:], dtype=np.asarray(val).dtype)
            out[key][part] = val
    return out


def _worker(jobs, runs, params, record_every, exact, queue, options):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    prog = (lambda k: queue.put(k)) if queue is not None else None
    return _simulate_runs(jobs, runs, params, record_every, exact, prog, options)


def _split_results(jobs, runs, out) -> list[dict]:
    res = []
    for ji in range(len(jobs)):
        sel = np.array([q for q, (j, _) in enumerate(runs) if j == ji])
        d = {}
        for key, val in out.items():
            d[key] = val if (key == "t" or np.ndim(val) == 0) else val[sel]
        res.append(d)
    return res


def _simulate_runs(jobs, runs, params: Params, record_every: int, exact: bool, progress, options) -> dict:
    # AS runs first, so that the AS and CLF subsets are slices (views) of the batch arrays
    order = sorted(range(len(runs)), key=lambda q: (jobs[runs[q][0]].method != "as", q))
    out = _simulate_sorted(jobs, [runs[q] for q in order], params, record_every, exact, progress, options)
    inv = np.argsort(order)
    return {k: (v if (k == "t" or np.ndim(v) == 0) else v[inv]) for k, v in out.items()}


def _simulate_sorted(jobs, runs, params: Params, record_every: int, exact: bool, progress, options) -> dict:
    P = params
    n = P.n
    R = len(runs)
    graphs = [jobs[j].graph for j, _ in runs]
    seeds = [jobs[j].seeds[r] for j, r in runs]
    is_as = np.array([jobs[j].method == "as" for j, _ in runs])
    Ra = int(is_as.sum())
    ia, ic = slice(0, Ra), slice(Ra, R)           # runs are sorted: AS first

    # union of edges; per-run mask only when graphs differ
    edge_sets = {tuple(map(tuple, g.edges.tolist())) for g in graphs}
    if len(edge_sets) == 1:
        edges, ew = graphs[0].edges, None
    else:
        edges = np.array(sorted(set().union(*edge_sets)), dtype=int)
        index = {tuple(e): k for k, e in enumerate(edges.tolist())}
        ew = np.zeros((R, len(edges)))
        for r, g in enumerate(graphs):
            ew[r, [index[tuple(e)] for e in g.edges.tolist()]] = 1.0
    M = len(edges)
    E = B.incidence(n, edges)
    ew_as = None if ew is None else ew[ia]
    ew_c = None if ew is None else ew[ic]
    if ew is not None:
        eye_ew = np.eye(3) * ew[..., None, None]

    p, p_hat = batch_initial_conditions(seeds, P)
    p_des = circle_formation(n, P.formation_radius)
    z_des = B.edge_vectors(p_des, edges)
    W = GR.initial_blocks(M, P.g0, (R,))
    if ew is not None:
        W *= ew[..., None, None]

    steps = P.steps
    dt = P.dt
    rec_steps = record_steps(steps, record_every)
    rec_set = set(rec_steps)
    T_rec = len(rec_steps)
    rec = {k: np.zeros((R, T_rec)) for k in ("lambda4", "lambda5", "estimation_error", "formation_error",
                                             "max_speed")}
    peak = np.zeros(R)
    cbf_active_steps = np.zeros(R)
    cbf_infeasible = np.zeros(R, dtype=np.int64)
    tie_steps = np.zeros(R)
    spec_steps = np.zeros(R)

    tracker = EigenTracker(n, options.get("block", DEFAULT_BLOCK), options.get("refresh", DEFAULT_REFRESH),
                           exact=exact, shift=options.get("shift", DEFAULT_SHIFT),
                           iters=options.get("iters", DEFAULT_ITERS), compiled=options.get("compiled"))
    noise = BearingNoise(seeds, n, edges, P.bearing_noise) if P.bearing_noise > 0 else None
    tie_tol = P.tie_tol
    Q = GR.translation_complement(n)
    # compiled CBF first stage when numba is there (same results, tests/unit/test_engines_kernels.py)
    cbf = CK.cbf_filter if options.get("compiled") is not False else CBF.cbf_filter
    ri = 0
    last_report = 0
    for step in range(steps + 1):
        recording = step in rec_set
        # 1. bearings (true, then measured)
        beta, d = B.bearings(p, edges)
        beta_m = beta if noise is None else noise.apply(beta, step)
        # per-edge estimate differences, shared by the formation terms, the distances and the observer
        z_hat = B.edge_vectors(p_hat, edges)
        a_all, b_all = QP.formation_terms_from_edges(z_hat - z_des, E, P.gamma, ew)

        # 3. spectrum of G(t_k): AS runs every step, all runs when recording
        u = np.empty_like(p)
        lam45 = np.zeros((R, 2))
        if Ra:
            G_as = GR.assemble_deflated(W[ia], edges, n)
            w, V = tracker.update(G_as, step)
            mask = GR.tie_mask(w, tie_tol)
            redo = tracker.needs_exact(w, tie_tol, mask)
            if redo.any():
                # the cluster may extend past the block: exact eigh for these runs; the other rows are
                # padded with +inf eigenvalues (never tied) and zero vectors
                w_r, V_r = tracker._exact(G_as[redo], np.nonzero(redo)[0])
                K = w_r.shape[-1]
                w_full = np.full((Ra, K), np.inf)
                V_full = np.zeros((Ra, 3 * n - 3, K))
                w_full[:, : w.shape[-1]], V_full[..., : V.shape[-1]] = w, V
                w_full[redo], V_full[redo] = w_r, V_r
                w, V = w_full, V_full
                mask = GR.tie_mask(w, tie_tol)
            weights, size = GR.cluster_weights(w, tie_tol, mask)
            kc = int(size.max())
            lam45[ia] = w[:, :2]
            tie_steps[ia] += size > 1
            spec_steps[ia] += 1
            # 4. AS input
            d_hat = np.sqrt(np.einsum("rkx,rkx->rk", z_hat[ia], z_hat[ia]))
            Vc = np.matmul(Q, V[..., :kc]).reshape(Ra, n, 3, kc)
            g, scale = AS.gradient_cluster(Vc, weights[:, :kc], beta_m[ia], d_hat, edges, n, P.d_min, ew_as, E)
            c = AS.direction(g, scale, P.grad_eps)
            u[ia], _ = QP.as_input(a_all[ia], b_all[ia], c, P.k, P.eta)
        if Ra < R:
            u[ic] = QP.clf_input(a_all[ic], b_all[ic])
            if recording:
                wc = np.linalg.eigvalsh(GR.assemble_deflated(W[ic], edges, n))
                lam45[ic] = wc[:, :2]
                sz = GR.tie_mask(wc, tie_tol).sum(axis=-1)
                tie_steps[ic] += sz > 1
                spec_steps[ic] += 1
        # 5. saturation
        if P.u_max > 0:
            sp = np.linalg.norm(u, axis=-1, keepdims=True)
            u = u * np.minimum(1.0, P.u_max / np.maximum(sp, 1e-300))
        # 6. CBF on true positions
        if P.cbf:
            u, active, infeas = cbf(u, p, P.d_safe, P.gamma_c, P.r_prox)
            cbf_active_steps += active.any(axis=-1)
            cbf_infeasible += infeas.sum(axis=-1)
        speed = np.sqrt(np.einsum("rix,rix->ri", u, u)).max(axis=-1)
        peak = np.maximum(peak, speed)
        # 7. record
        if recording:
            rec["lambda4"][:, ri] = lam45[:, 0]
            rec["lambda5"][:, ri] = lam45[:, 1]
            rec["estimation_error"][:, ri] = MET.estimation_error(p_hat, p)
            rec["formation_error"][:, ri] = MET.formation_error(p, p_des)
            rec["max_speed"][:, ri] = speed
            ri += 1
        if step == steps:
            break
        # 8. integrate (explicit Euler, all rates from the t_k values)
        p_hat = p_hat + dt * OBS.observer_rate_from_edges(z_hat, u, beta_m, E, P.k_e, ew)
        # W += dt (-rho W + Pi) (9), fused: Pi = I - beta beta^T (masked for absent edges)
        # (in place: W is not referenced elsewhere; bb is a fresh temporary)
        bb = beta_m[..., :, None] * beta_m[..., None, :]
        bb *= -dt
        if ew is None:
            bb += dt * np.eye(3)
        else:
            bb *= ew[..., None, None]
            bb += dt * eye_ew
        W *= 1.0 - dt * P.rho
        W += bb
        p = p + dt * u
        if progress is not None and (step + 1 - last_report >= 200):
            progress(step + 1 - last_report)
            last_report = step + 1
    if progress is not None and steps - last_report > 0:
        progress(steps - last_report)

    out = dict(rec)
    out["t"] = np.array(rec_steps, dtype=float) * dt
    out["lambda4_final"] = rec["lambda4"][:, -1].copy()
    out["estimation_error_final"] = rec["estimation_error"][:, -1].copy()
    out["formation_error_final"] = rec["formation_error"][:, -1].copy()
    out["peak_speed"] = peak
    out["cbf_active_fraction"] = cbf_active_steps / (steps + 1)
    out["cbf_infeasible_count"] = cbf_infeasible
    out["tie_fraction"] = tie_steps / np.maximum(spec_steps, 1)
    out["p_final"] = p
    out["p_hat_final"] = p_hat
    return out
