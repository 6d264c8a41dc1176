"""Batched centralized simulator: exact global quantities, many runs advanced at once (docs/method.md;
result dict: docs/DESIGN.md, "Simulator result contract").

`BatchSim` holds the state of a batch of runs (leading run axis: positions p, estimates p_hat, Gramian
blocks W, the eigen tracker, the records) and `step()` advances it by dt; `finish()` takes the last record
at t = T and returns the result dict. `simulate` / `simulate_many` build the batches, run them (in one
process or split over `workers` forked processes) and split the results per job.

Runs of different graphs and methods can share one batch (`simulate_many`): the batch then works on the
union of the graphs' edges, and a per-run 0/1 edge mask removes the edges a run's graph does not have
(absent edges keep W = 0 exactly, so G, the observer and the formation terms are those of the run's own
graph). The AS runs come first in a batch, so the AS and CLF subsets are slices (views) of its arrays.

One explicit-Euler step of length dt from the state (p, p_hat, W) at t_k, one BatchSim method each, in
this order:
  1. `measure`: true bearings beta, distances d of the graph edges from p; measured bearings = beta, or
     with `bearing_noise` > 0: normalize(beta + sigma * Pi_beta xi), xi ~ N(0, I3) (about sigma rad per
     axis); the per-edge estimate differences and the formation terms a, b (22) from p_hat;
  2. `rates`: the Gramian rate W' = -rho W + Pi(measured) (9) (its Pi part; the observer rate (8) needs the
     applied input and is taken in 8);
  3. `spectrum`: AS runs: lambda4 and the tied cluster of G(t_k) (exact eigh, or the fast tracker of
     tracker.py); CLF runs, only when recording: exact eigvalsh;
  4. `nominal_input`: u_nom: AS (28) with c_i from the tie-averaged gradient (estimated distances), or
     CLF-only, both from the estimates p_hat;
     With `as_law` "smooth" (docs/method.md, "Smooth active sensing"): c_i from the surrogate's gradient
     sum_k pi_k grad lambda_k' over the K = as_modes lowest pairs (core.spectral_surrogate; the tracker's block
     holds K + 2), and the rate-bounded QP (qp_clf.as_rate_input) pulled toward the measured velocity v
     (the integrator: the last applied input; the lag: the flown velocity), minus u_ff on the rotating task;
  5. `saturate`: optional |u_i| <= u_max (u_max > 0);
  6. `cbf`: CBF filter on the *true* relative positions of drones within r_prox (core.cbf); with the `lag`
     vehicle, the braking-distance filter of core.vehicle_cbf on the true relative positions and flown
     velocities;
  7. `record`: peak speed and the smallest pairwise distance every step; when due: lambda4, lambda5 of G(t_k)
     (AS: as in 3, the tracked ones with exact=False; CLF: exact), errors at t_k, max_i |u_i(t_k)|, the
     smallest pairwise distance;
  8. `integrate`: p += dt u, p_hat += dt (u - k_e L_beta p_hat), W += dt W'   (all from the t_k values).
Vehicle (Params.vehicle; docs/method.md, "Vehicle models"): `integrator` is the step above, bit for bit. With
`lag` the batch also holds the flown velocities v (R, N, 3), zero at t = 0; step 8 flies the lag's exact
zero-order-hold step, (p, v) <- Lag.step(p, v, u, dt), and the observer (8) integrates the velocity the drone
measures at the end of the step, p_hat += dt (v(t_k + dt) - k_e L_beta p_hat) -- what a distributed agent
does with its odometry (distributed/agent.py); with the integrator v(t_k + dt) = u, today's step. The flown
acceleration |v(t_k + dt) - v(t_k)| / dt is recorded every step (peak and mean over steps and drones; for the
integrator it is |u(t_k) - u(t_k - dt)| / dt, unbounded as dt -> 0). `rotorpy` is refused: the batch has no
quadrotor model (engines/world.py flies it).
Sensing model (docs/method.md, "Sensing constraints"; core.sensing): with a limited camera
(`Params.sensing_limited`: fov < 360 or sensing_range > 0), or when the option `sensing=True` forces it,
each run carries headings psi (R, N), started by core.sensing.initial_headings(Params.initial_heading) at
the initial ESTIMATES p_hat(0) (what a drone knows at start; the World and the agent nodes use the same, so
every backend starts from the same headings). Then
  1. `measure` also takes the directed weights w_ij, w_ji from the TRUE bearings, distances and headings
     (what the camera sees), masked by the edge mask, and the edge weights W_k = 1/2 (w_ij + w_ji);
  2. and 8. the Gramian (9) and the observer (8) use W_k Pi_k where the unlimited sensor uses the 0/1 mask:
     the edge block 1/2 (w_ij Pi(beta_ij) + w_ji Pi(beta_ji)) is exactly W_k Pi_k here, because the
     measured bearing of an edge is drawn once per edge (noise.py), so Pi(beta_ji) = Pi(-beta_ij) = Pi(beta_ij);
  4. AS: g, h from core.sensing.gradient (the model's weights at the ESTIMATED distances and the measured
     bearings; the Gramian uses the weights the camera reports), c_i from the position part g only, and
     omega_i = heading_command(h) (Params.yaw_law "gradient"; "centroid": CLF-only's law); CLF-only: omega
     from centroid_yaw_rate of the estimates;
  7. when recording: the number of sensing edges (w > 0 in either direction) and whether the sensing
     framework is infinitesimally bearing rigid at the true positions (sensing_rigidity);
  8. psi <- heading_step(psi, omega, dt).
A batch may give its runs different cameras (jobs with their own camera, `simulate_many`):
the camera's fields are then per-run arrays (core.sensing.Camera.per_run), so a sensor sweep is one batch.
The CBF and the formation task do not change (proximity sensing stays omnidirectional). With the default
sensor the engine takes the code path without headings, so the results are bit for bit those of the
unlimited law; the forced path agrees with it to round-off (tests/unit/test_engines_sensing.py).

Steps 1 and 3-7 are also evaluated at t = T by `finish()` (with the input the state at T would get), so `t`
includes 0 and T. CLF-only runs need no spectrum to act: it is computed only when recording.

Tolerance of the fast path (exact=False), tests/unit/test_engines_centralized.py: per step lambda4, lambda5
within 1e-5 relative and the tie-cluster projector within 1e-3 of eigh; final metrics agree in
distribution (docs/performance.md, "Centralized simulator": the AS law is discontinuous, so no path, not even the exact
one under round-off, is reproducible trajectory by trajectory over long horizons). With numba installed
the tracker step and its tie mask, the first stage of the CBF filter, the Gramian input, the per-edge
quantities of step 1 and of the observer, the AS gradient's edge terms, direction and QP terms, the motion
records, the sensing weights and the lag's step and filter run compiled (kernels/; the step-1, observer, AS-law,
tie-mask and motion-record kernels give the numpy forms' numbers bit for bit, tests/unit/test_engines_kernels.py);
`compiled=False` or BEARING_AS_NUMBA=0 keeps the numpy forms.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from bearing_as_agent.core import active_sensing as AS
from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import cbf as CBF
from bearing_as_agent.core import formation as FT
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core import observer as OBS
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core import sensing as SEN
from bearing_as_agent.core import spectral_surrogate as SS
from bearing_as_agent.core import vehicle_cbf as VCBF
from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import batch_initial_conditions, desired_formation
from bearing_as_agent.core.vehicle import MODELS, Lag

from bearing_as_sim.engines.contract import check_job, record_steps, resolve_record_every
from bearing_as_sim.engines.kernels import cbf as CK
from bearing_as_sim.engines.kernels import edges as EK
from bearing_as_sim.engines.kernels import gramian as GK
from bearing_as_sim.engines.kernels import metrics as MK
from bearing_as_sim.engines.kernels import qp as QK
from bearing_as_sim.engines.kernels import sensing as SK
from bearing_as_sim.engines.kernels import tracker as TK
from bearing_as_sim.engines.kernels import vehicle as VK
from bearing_as_sim.engines.noise import BearingNoise
from bearing_as_sim.engines.tracker import (DEFAULT_BLOCK, DEFAULT_ITERS, DEFAULT_REFRESH, DEFAULT_SHIFT,
                                            EigenTracker)

PROGRESS_EVERY = 200   # steps between progress reports
ERROR_CHUNK = 64       # recorded states whose errors are computed in one call (BatchSim.flush_errors)


# --------------------------------------------------------------------------------------------------
# one batch

def union_edges(graphs) -> tuple[np.ndarray, np.ndarray | None]:
    """The union of the graphs' edges (M, 2) and the per-run 0/1 edge mask (R, M), None when all graphs
    have the same edges."""
    edge_sets = {tuple(map(tuple, g.edges.tolist())) for g in graphs}
    if len(edge_sets) == 1:
        return graphs[0].edges, None
    edges = np.array(sorted(set().union(*edge_sets)), dtype=int)
    index = {tuple(e): k for k, e in enumerate(edges.tolist())}
    ew = np.zeros((len(graphs), len(edges)))
    for r, g in enumerate(graphs):
        ew[r, [index[tuple(e)] for e in g.edges.tolist()]] = 1.0
    return edges, ew


def run_cameras(params: Params, sensors) -> list[SEN.Camera]:
    """The camera (core.sensing.Camera, checked where it was made) of each run or job: its own, or the params'
    where it has None."""
    own = SEN.Camera(params.fov, params.sensing_range)
    return [own if s is None else s for s in sensors]


def check_vehicle(params: Params) -> None:
    """One-line ParamError for a vehicle the batch cannot fly (it flies the core models, core.vehicle.MODELS)."""
    if params.vehicle not in MODELS:
        raise ParamError(f"vehicle {params.vehicle!r} cannot run in the batched centralized engine (it flies "
                         f"{' and '.join(MODELS)}): use the distributed backend or the bringup", "vehicle")


def sensing_on(cameras, force) -> bool:
    """Whether a batch takes the sensing path: forced, or a limited camera (Camera.limited) among its runs."""
    return bool(force) or any(c.limited for c in cameras)


class BatchSim:
    """The state of a batch of runs at t_k = k dt and one explicit-Euler step (module docstring, steps 1-8).
    graphs, methods, seeds: one per run, the AS runs first. Options as for `simulate`."""

    def __init__(self, graphs, methods, seeds, params: Params, record_every: int, exact: bool = False,
                 sensors=None, **options):
        P = self.P = params
        check_vehicle(P)
        n = self.n = P.n
        R = self.R = len(graphs)
        is_as = np.array([m == "as" for m in methods])
        Ra = self.Ra = int(is_as.sum())
        if not is_as[:Ra].all():
            raise ParamError("a batch needs its AS runs first")
        self.ia, self.ic = slice(0, Ra), slice(Ra, R)

        self.edges, self.ew = union_edges(graphs)
        M = len(self.edges)
        self.E = B.incidence(n, self.edges)
        self.ew_as = None if self.ew is None else self.ew[self.ia]

        # state at t_k
        self.k = 0
        self.p, self.p_hat = batch_initial_conditions(seeds, P)
        self.p_des = desired_formation(P)
        FT.check_formation_task(P, self.p_des)
        self.z_des = B.edge_vectors(self.p_des, self.edges)
        # formation task (docs/method.md, "Formation tasks"): the yaw-free fit's last theta per run, and the
        # rotating reference's feed-forward (zero for the paper's fixed, oriented task)
        self.yaw_free = P.yaw_free
        self.yaw_fit = FT.YawFit(np.zeros(R)) if self.yaw_free else None
        self.u_ff = None
        self.W = GR.initial_blocks(M, P.g0, (R,))
        if self.ew is not None:
            self.W *= self.ew[..., None, None]

        self.steps = P.steps
        self.rec_steps = record_steps(self.steps, record_every)
        self.rec_set = set(self.rec_steps)
        self.ri = 0   # next record column
        self.rec = {key: np.zeros((R, len(self.rec_steps)))
                    for key in ("lambda4", "lambda5", "estimation_error", "formation_error",
                                "formation_error_yawfree", "max_speed")}
        self.peak = np.zeros(R)
        self.cbf_active_steps = np.zeros(R)
        self.cbf_infeasible = np.zeros(R, dtype=np.int64)
        self.tie_steps = np.zeros(R)
        self.spec_steps = np.zeros(R)
        # motion quality: chatter = mean over the second half of max_i |u_i(t) - u_i(t - dt)|; how often and
        # by how much the filtered (post-CBF) speed exceeds u_max
        self.u_last = None
        self.chatter_sum = np.zeros(R)
        self.chatter_steps = 0
        self.over_u_max_steps = np.zeros(R)
        self.over_u_max = np.zeros(R)
        # vehicle: the lag (None: the integrator, today's step), the flown velocities and their acceleration;
        # separation: the smallest pairwise distance and the steps with a pair below d_safe
        self.lag = Lag(P.vehicle_tau, P.a_max) if P.vehicle == "lag" else None
        self.v = np.zeros_like(self.p)
        self.accel_peak = np.zeros(R)
        self.accel_sum = np.zeros(R)
        self.pairs = MET.pair_index(n)
        self.min_distance = np.full(R, np.inf)
        self.below_ds_steps = np.zeros(R, dtype=np.int64)
        self.rec["min_pair_distance"] = np.zeros((R, len(self.rec_steps)))
        # the errors of the recorded states, computed ERROR_CHUNK records at a time (record, flush_errors)
        self.err_p = np.empty((R, ERROR_CHUNK, n, 3))
        self.err_p_hat = np.empty((R, ERROR_CHUNK, n, 3))
        self.err_used, self.err_first = 0, 0

        opt = options.get
        # the smooth AS law (docs/method.md, "Smooth active sensing") needs its K lowest pairs inside the
        # tracked block, with the tracker's margin of two
        self.smooth = P.as_law == "smooth"
        block = opt("block", DEFAULT_BLOCK)
        if self.smooth:
            block = max(block, P.as_modes + 2)
        self.tracker = EigenTracker(n, block, opt("refresh", DEFAULT_REFRESH), exact=exact,
                                    shift=opt("shift", DEFAULT_SHIFT), iters=opt("iters", DEFAULT_ITERS),
                                    compiled=opt("compiled"))
        self.noise = BearingNoise(seeds, n, self.edges, P.bearing_noise) if P.bearing_noise > 0 else None
        self.Q = GR.translation_complement(n)
        # compiled CBF first stage when numba is there (same results, tests/unit/test_engines_kernels.py)
        self.cbf_filter = CK.cbf_filter if options.get("compiled") is not False else CBF.cbf_filter
        # and the sensing weights (kernels/sensing.py, the same contract as core.sensing's)
        fast = options.get("compiled") is not False
        self.directed_weights = SK.directed_weights if fast else SEN.directed_weights
        # and the lag's step and safety filter (kernels/vehicle.py; the numpy forms of core.vehicle, core.vehicle_cbf)
        self.lag_step = VK.lag_step if fast else (lambda model, p, v, u, dt: model.step(p, v, u, dt))
        self.lag_filter = VK.lag_filter if fast else VCBF.vehicle_cbf_filter
        # and the per-edge quantities of measure and the observer's projection (kernels/edges.py)
        self.fixed_task = not self.yaw_free and P.rotation_rate == 0.0
        self.measure_edges = EK.measure if fast else EK.measure_numpy
        self.project = EK.project if fast else EK.project_numpy
        self.as_input = QK.as_input if fast else QK.as_input_numpy
        self.edge_terms = QK.edge_terms if fast else AS.edge_terms
        self.cluster_products = QK.cluster_products if fast else AS.cluster_products
        self.count_cbf = CK.count_steps if fast else CK.count_steps_numpy
        self.weight_grads = SK.directed_weight_grads if fast else SEN.directed_weight_grads
        self.gramian_input = GK.dt_pi if fast else GK.dt_pi_numpy
        self.assemble = GK.assemble_deflated if fast else GR.assemble_deflated
        # and the per-step motion metrics (kernels/metrics.py, core.metrics' numbers)
        self.track_motion = MK.track_motion if fast else MK.track_motion_numpy
        self.accumulate_chatter = MK.accumulate_chatter if fast else MK.accumulate_chatter_numpy
        self.accumulate_acceleration = MK.accumulate_acceleration if fast else MK.accumulate_acceleration_numpy
        self.init_sensing(graphs, opt("sensing"), sensors)

    def init_sensing(self, graphs, force, sensors=None) -> None:
        """Headings and sensing records when a camera is limited (or `force` is True); otherwise
        `self.sensing` is False and the unlimited law's code path runs. sensors: None (every run has the
        params' camera) or one core.sensing.Camera per run, None for the params' camera."""
        P = self.P
        cameras = run_cameras(P, sensors or [None] * self.R)
        self.sensing = sensing_on(cameras, force)
        self.Wk = self.ew   # the observer's and the Gramian's edge weight: the 0/1 mask without sensing
        if not self.sensing:
            return
        # one scalar camera when the runs share it (the same floats as Params' camera), else one per run
        same = all(c == cameras[0] for c in cameras)
        self.camera = cameras[0] if same else SEN.Camera.per_run(cameras)
        self.camera_as = self.camera.rows(self.ia)
        # each run's own graph (not the batch's union of edges) chooses where its cameras start
        self.psi = np.stack([SEN.initial_headings(P.initial_heading, self.p_hat[r], g.edges)
                             for r, g in enumerate(graphs)])
        self.omega = np.zeros((self.R, self.n))
        self.ew_clf = None if self.ew is None else self.ew[self.ic]
        for key in ("sensing_edges", "sensing_rigid"):
            self.rec[key] = np.zeros((self.R, len(self.rec_steps)))

    @property
    def recording(self) -> bool:
        """Whether t_k is a recorded time."""
        return self.k in self.rec_set

    def step(self) -> None:
        """Advance the batch from t_k to t_k + dt."""
        self.measure()
        self.rates()
        self.spectrum()
        self.nominal_input()
        self.saturate()
        self.cbf()
        self.record()
        self.integrate()

    def finish(self) -> dict:
        """The last record, at t = T (with the input the state at T would get), then the result dict."""
        if self.k != self.steps:
            raise RuntimeError(f"finish() at step {self.k} of {self.steps}: step() the batch to t = T first")
        self.measure()
        self.spectrum()
        self.nominal_input()
        self.saturate()
        self.cbf()
        self.record()
        return self.result()

    # 1.
    def measure(self) -> None:
        """True bearings, measured bearings, per-edge estimate differences and the formation terms."""
        if self.fixed_task:
            # the paper's oriented task aims at the fixed p^d_ij: the per-edge quantities in one compiled loop
            # (kernels/edges.py, the numbers of the numpy forms below)
            self.beta, self.d, self.z_hat, z_err, sq, self.d_hat = self.measure_edges(self.p, self.p_hat,
                                                                                      self.edges, self.z_des)
        else:
            self.beta, self.d = B.bearings(self.p, self.edges)
            # per-edge estimate differences, shared by the formation terms, the distances and the observer
            self.z_hat = B.edge_vectors(self.p_hat, self.edges)
            z_err, sq, self.d_hat = self.z_hat - self.task_edges(), None, None
        self.beta_m = self.beta if self.noise is None else self.noise.apply(self.beta, self.k)
        if self.sensing:
            # what the cameras see: the true geometry and headings
            self.w_ij, self.w_ji = self.directed_weights(self.beta, self.d, self.psi, self.edges, self.camera)
            if self.ew is not None:
                self.w_ij, self.w_ji = self.w_ij * self.ew, self.w_ji * self.ew
            self.Wk = SEN.edge_weights(self.w_ij, self.w_ji)
        self.a, self.b = QP.formation_terms_from_edges(z_err, self.E, self.P.gamma, self.ew, sq=sq)

    def task_edges(self) -> np.ndarray:
        """The desired edge vectors the formation terms aim at: p^d_ij (oriented), R_z(theta*) p^d_ij per run
        (yaw-free, theta* fitted to the estimates), or R_z(W t) p^d_ij (rotating reference, which also sets
        the feed-forward u_ff)."""
        P = self.P
        if self.yaw_free:
            A, B_, S = FT.rotation_sums(self.z_hat, self.z_des, self.ew)
            return FT.rotate_z(self.z_des, self.yaw_fit.step(A, B_, S))
        if P.rotation_rate != 0.0:
            t = self.k * P.dt
            self.u_ff = FT.feedforward(self.p_des, P.rotation_rate, t)
            return FT.rotate_z(self.z_des, P.rotation_rate * t)
        return self.z_des

    # 2.
    def rates(self) -> None:
        """dt * (Pi of the measured bearings) (9), masked for absent edges: the Gramian's input this step."""
        if not self.sensing:   # one compiled loop when numba is there (kernels/gramian.py, the same bits)
            self.dt_pi = self.gramian_input(self.beta_m, self.P.dt, self.ew)
            return
        # dt W_k Pi_k, W_k = 1/2 (w_ij + w_ji) (already masked); a fresh temporary, filled in place
        bb = self.beta_m[..., :, None] * self.beta_m[..., None, :]
        bb *= -self.P.dt
        bb += self.P.dt * np.eye(3)
        bb *= self.Wk[..., None, None]
        self.dt_pi = bb

    # 3.
    def spectrum(self) -> None:
        """lambda4, lambda5 of G(t_k) and the tied cluster: AS runs every step, CLF runs when recording."""
        P, ia, ic, tie_tol = self.P, self.ia, self.ic, self.P.tie_tol
        self.lam45 = np.zeros((self.R, 2))
        if self.Ra:
            G_as = self.assemble(self.W[ia], self.edges, self.n)
            w, self.V, mask, size = self.tracker.eigenpairs(G_as, self.k, tie_tol)
            if self.smooth:   # the surrogate's weights pi_k on the K lowest pairs (core.spectral_surrogate)
                self.pi = SS.surrogate_weights(w[:, :P.as_modes], P.as_power)[1]
            self.weights, size = GR.cluster_weights(w, tie_tol, mask, size)
            self.sizes = size
            self.lam45[ia] = w[:, :2]
            self.tie_steps[ia] += size > 1
            self.spec_steps[ia] += 1
        if self.Ra < self.R and self.recording:
            wc = np.linalg.eigvalsh(self.assemble(self.W[ic], self.edges, self.n))
            self.lam45[ic] = wc[:, :2]
            sz = GR.tie_mask(wc, tie_tol).sum(axis=-1)
            self.tie_steps[ic] += sz > 1
            self.spec_steps[ic] += 1

    # 4.
    def nominal_input(self) -> None:
        """u_nom from the estimates: AS (28) with the tie-averaged gradient direction, or CLF-only."""
        P, ia, ic, Ra, n = self.P, self.ia, self.ic, self.Ra, self.n
        self.u = np.empty_like(self.p)
        if Ra:
            if self.d_hat is None:
                z = self.z_hat[ia]
                d_hat = np.sqrt(np.einsum("rkx,rkx->rk", z, z))
            else:
                d_hat = self.d_hat[ia]
            # Each run's gradient over exactly its own tied cluster (size kc): padding a run's cluster with
            # zero-weight vectors to the batch's largest would change the order of its sums (numpy's SIMD
            # accumulators), so its numbers would depend on its batch. One pass per cluster size present.
            sizes = self.sizes
            # one pass when every run has the same cluster size (np.unique costs more than this);
            # the smooth law: one pass over its K lowest pairs
            kcs = (np.array([P.as_modes]) if self.smooth else
                   sizes[:1] if (sizes == sizes[0]).all() else np.unique(sizes))
            for kc in kcs.tolist():
                # a pass of several takes only its own runs (without the sensing model: its per-run terms
                # give a run the same numbers in any subset of the batch, tests/unit/test_engines_centralized.py);
                # on the line graph most steps have a few tied runs, and a pass over all runs would double the cost
                rows = None if len(kcs) == 1 else np.nonzero(sizes == kc)[0]
                g_k, scale_k, h_k = self.gradient(int(kc), d_hat, None if self.sensing else rows)
                if rows is None:
                    g, scale, h = g_k, scale_k, h_k
                    break
                if kc == kcs[0]:
                    g = np.empty((Ra,) + g_k.shape[1:])
                    scale = np.empty((Ra,) + scale_k.shape[1:])
                    h = None if h_k is None else np.empty_like(h_k)
                if self.sensing:
                    g_k, scale_k = g_k[rows], scale_k[rows]
                g[rows], scale[rows] = g_k, scale_k
                if h is not None:
                    h[rows] = h_k[rows]
            if self.sensing:
                self.omega[ia] = (SEN.heading_command(h, P.k_psi, P.yaw_rate_max) if P.yaw_law == "gradient" else
                                  SEN.centroid_yaw_rate(self.p_hat[ia], self.psi[ia], self.edges, P.k_psi,
                                                        P.yaw_rate_max, self.ew_as))
            if not self.smooth:   # the direction and the QP's per-drone terms in one compiled loop (kernels/qp.py)
                self.u[ia], _ = self.as_input(g, scale, self.a[ia], self.b[ia], P.grad_eps, P.k, P.eta)
            else:
                c = AS.direction(g, scale, P.grad_eps)   # from the position part only
                # the rate term pulls the QP's input (before the feed-forward) toward the measured velocity
                v = self.v[ia] if self.u_ff is None else self.v[ia] - self.u_ff
                self.u[ia], _ = QP.as_rate_input(self.a[ia], self.b[ia], c, v, P.k, P.eta, P.as_rate_weight)
        if Ra < self.R:
            self.u[ic] = QP.clf_input(self.a[ic], self.b[ic])
            if self.sensing:
                self.omega[ic] = SEN.centroid_yaw_rate(self.p_hat[ic], self.psi[ic], self.edges, P.k_psi,
                                                       P.yaw_rate_max, self.ew_clf)
        if self.u_ff is not None:   # rotating reference: the QP/CLF law acts on v = u - u_ff (V' = sum a_i^T v_i)
            self.u += self.u_ff

    def gradient(self, kc: int, d_hat: np.ndarray, rows: np.ndarray | None = None):
        """(g, scale, h) of every AS run over the first kc vectors of its cluster (h: the heading part, None
        without the sensing model); nominal_input keeps the rows whose cluster has kc vectors. rows (indices
        into the AS runs; not with the sensing model): only those runs, in that order."""
        P, ia, n = self.P, self.ia, self.n
        V, beta, ew = self.V, self.beta_m[ia], self.ew_as
        weights = self.pi if self.smooth else self.weights[:, :kc]
        if rows is not None:
            V, beta, weights, d_hat = V[rows], beta[rows], weights[rows], d_hat[rows]
            ew = None if ew is None else ew[rows]
        Vc = np.matmul(self.Q, V[..., :kc]).reshape(len(V), n, 3, kc)
        if self.sensing:
            # the model's weights at the estimated distances; the heading part h turns the camera
            g, h, scale = SEN.gradient(Vc, beta, d_hat, self.psi[ia], self.edges, self.camera_as,
                                       P.d_min, weights=weights, edge_mask=ew, E=self.E,
                                       weight_grads=self.weight_grads)
            return g, scale, h
        # AS.gradient_cluster, its cluster products and per-edge terms in compiled loops (kernels/qp.py)
        Sb, trS, _ = self.cluster_products(Vc, weights, beta, self.edges)
        g, scale = AS.gradient_from_edge_terms(*self.edge_terms(Sb, trS, beta, d_hat, P.d_min, ew), self.E)
        return g, scale, None

    # 5.
    def saturate(self) -> None:
        """|u_i| <= u_max when u_max > 0."""
        if self.P.u_max > 0:
            sp = np.linalg.norm(self.u, axis=-1, keepdims=True)
            self.u = self.u * np.minimum(1.0, self.P.u_max / np.maximum(sp, 1e-300))

    # 6.
    def cbf(self) -> None:
        """The CBF filter on the true positions; counts the steps it acted and the infeasible instances."""
        P = self.P
        if P.cbf and self.lag is not None:
            self.u, active, infeas = self.lag_filter(self.lag, self.u, self.p, self.v, P.d_safe, P.gamma_c, P.r_prox,
                                                     P.dt)
            self.count_cbf(active, infeas, self.cbf_active_steps, self.cbf_infeasible)
        elif P.cbf:
            self.u, active, infeas = self.cbf_filter(self.u, self.p, P.d_safe, P.gamma_c, P.r_prox)
            self.count_cbf(active, infeas, self.cbf_active_steps, self.cbf_infeasible)

    # 7.
    def record(self) -> None:
        """Peak speed and separation (every step); the series at t_k when it is a recorded time."""
        speed, dmin = self.track_motion(self.p, self.u, self.pairs, self.P.d_safe, self.peak, self.min_distance,
                                        self.below_ds_steps)
        if self.P.u_max > 0:
            excess = speed - self.P.u_max
            self.over_u_max_steps += excess > 1e-9 * self.P.u_max
            self.over_u_max = np.maximum(self.over_u_max, excess)
        if 2 * self.k >= self.steps and self.u_last is not None:
            self.accumulate_chatter(self.u, self.u_last, self.chatter_sum)
            self.chatter_steps += 1
        self.u_last = self.u
        if self.recording:
            rec, ri = self.rec, self.ri
            rec["lambda4"][:, ri] = self.lam45[:, 0]
            rec["lambda5"][:, ri] = self.lam45[:, 1]
            self.defer_errors(ri)
            rec["max_speed"][:, ri] = speed
            rec["min_pair_distance"][:, ri] = dmin
            if self.sensing:
                rigid, count = SEN.sensing_rigidity(self.p, self.edges, self.w_ij, self.w_ji)
                rec["sensing_edges"][:, ri] = count
                rec["sensing_rigid"][:, ri] = rigid
            self.ri += 1

    def defer_errors(self, ri: int) -> None:
        """Keep the state of record column ri for its errors (flush_errors)."""
        if self.err_used == 0:
            self.err_first = ri
        self.err_p[:, self.err_used] = self.p
        self.err_p_hat[:, self.err_used] = self.p_hat
        self.err_used += 1
        if self.err_used == ERROR_CHUNK:
            self.flush_errors()

    def flush_errors(self) -> None:
        """The estimation, formation and yaw-free formation errors of the kept records, in one call each.
        Why: at one run per batch each error is a dozen small numpy calls per record (most of a CLF step's
        record cost); over a chunk of records the call overhead is paid once. Exact: each error is a
        per-state formula (elementwise, and sums over the drones and over x, y, z, whose order the extra
        axis of records does not change), so every number is the one-record call's, bit for bit
        (tests/unit/test_engines_centralized.py)."""
        m = self.err_used
        if m == 0:
            return
        p = np.ascontiguousarray(self.err_p[:, :m])
        p_hat = np.ascontiguousarray(self.err_p_hat[:, :m])
        cols = slice(self.err_first, self.err_first + m)
        self.rec["estimation_error"][:, cols] = MET.estimation_error(p_hat, p)
        self.rec["formation_error"][:, cols] = MET.formation_error(p, self.p_des)
        self.rec["formation_error_yawfree"][:, cols] = MET.formation_error_yawfree(p, self.p_des)
        self.err_used = 0

    # 8.
    def integrate(self) -> None:
        """Explicit Euler, all rates from the t_k values (the lag: its exact step); t_k -> t_k + dt."""
        dt = self.P.dt
        if self.lag is None:
            v = self.u                               # the integrator flies its command
        else:
            p, v = self.lag_step(self.lag, self.p, self.v, self.u, dt)
        # the observer integrates the velocity the drone measures (module docstring, "Vehicle")
        Pz = self.project(self.z_hat, self.beta_m, self.Wk)
        self.p_hat = self.p_hat + dt * OBS.observer_rate_from_edges(self.z_hat, v, self.beta_m, self.E,
                                                                    self.P.k_e, self.Wk, Pz=Pz)
        # W += dt (-rho W + Pi) (9), fused and in place (W is not referenced elsewhere)
        self.W *= 1.0 - dt * self.P.rho
        self.W += self.dt_pi
        self.p = self.p + dt * self.u if self.lag is None else p
        self.accumulate_acceleration(v, self.v, dt, self.accel_peak, self.accel_sum)
        self.v = v
        if self.sensing:
            self.psi = SEN.heading_step(self.psi, self.omega, dt)
        self.k += 1

    def result(self) -> dict:
        """The result dict of the batch's runs (docs/DESIGN.md, "Simulator result contract")."""
        self.flush_errors()
        rec, steps = self.rec, self.steps
        out = dict(rec)
        out["t"] = np.array(self.rec_steps, dtype=float) * self.P.dt
        out["lambda4_final"] = rec["lambda4"][:, -1].copy()
        out["estimation_error_final"] = rec["estimation_error"][:, -1].copy()
        out["formation_error_final"] = rec["formation_error"][:, -1].copy()
        out["formation_error_yawfree_final"] = rec["formation_error_yawfree"][:, -1].copy()
        out["chatter"] = self.chatter_sum / max(self.chatter_steps, 1)
        if self.P.u_max > 0:
            out["over_u_max_fraction"] = self.over_u_max_steps / (steps + 1)
            out["over_u_max_peak"] = np.maximum(self.over_u_max, 0.0)
        if self.yaw_free:
            out["yaw_fit_held_count"] = self.yaw_fit.held_count
        out["peak_speed"] = self.peak
        out["min_distance"] = self.min_distance
        out["below_ds_steps"] = self.below_ds_steps
        out["accel_peak"] = self.accel_peak
        out["accel_mean"] = self.accel_sum / max(steps, 1)
        out["cbf_active_fraction"] = self.cbf_active_steps / (steps + 1)
        out["cbf_infeasible_count"] = self.cbf_infeasible
        out["tie_fraction"] = self.tie_steps / np.maximum(self.spec_steps, 1)
        if self.sensing:   # per run, over the recorded times (t = 0 and T included)
            out["sensing_edges_mean"] = rec["sensing_edges"].mean(axis=1)
            out["rigid_fraction"] = rec["sensing_rigid"].mean(axis=1)
            out["psi_final"] = self.psi
        out["p_final"] = self.p
        out["p_hat_final"] = self.p_hat
        out["v_final"] = self.v
        return out


# --------------------------------------------------------------------------------------------------
# jobs, workers, results

@dataclass
class _Job:
    graph: Graph
    method: str
    seeds: list
    sensor: SEN.Camera | None = None   # this job's cameras; None: the params' camera


def simulate(graph: Graph, params: Params, seeds, method: str, record_every: int | None = None,
             exact: bool = False, progress=None, workers: int = 1, **options) -> dict:
    """Simulate len(seeds) runs of `method` ('as' | 'clf') on `graph`; run r starts from
    core.scenario.initial_conditions(seeds[r], params). Returns the result dict
    (docs/DESIGN.md, "Simulator result contract").
    `exact=True`: exact eigh of G every step (reference path). `progress`: callable(k) called with the
    number of steps just completed. `workers` > 1 splits the runs over processes.
    Options: `block`, `refresh`, `shift`, `iters` (fast eigen tracking, tracker.py), `compiled` (False:
    the numpy forms of the tracker step and of the CBF filter even when numba is installed), `sensing`
    (True: the sensing model's code path even with the default sensor, which it must reproduce; a limited
    sensor, `params.sensing_limited`, always takes it)."""
    return simulate_many([(graph, method, seeds)], params, record_every, exact, progress, workers, **options)[0]


def simulate_many(jobs, params: Params, record_every: int | None = None, exact: bool = False,
                  progress=None, workers: int = 1, **options) -> list[dict]:
    """Several (graph, method, seeds) jobs advanced together in one batch (or split over `workers`
    processes, each a batch with a balanced share of AS and CLF runs). Returns one result dict per job.
    A job (graph, method, seeds, camera) has its own camera instead of the params' (a sensor sweep in one
    batch; every run gets what a batch of its own camera gives, tests/unit/test_engines_sensing.py): a
    core.sensing.Camera, or (fov, sensing_range), which is checked here by making its Camera."""
    jobs, runs, record_every, options = prepare(jobs, params, record_every, options)
    workers = max(1, min(int(workers), len(runs)))
    if options.get("compiled") is not False:
        warm_up(jobs, params, options)   # compile (or load numba's cache) once, before the workers fork
    if workers == 1:
        out = simulate_runs(jobs, runs, params, record_every, exact, progress, options)
    else:
        out = _parallel(jobs, runs, params, record_every, exact, progress, options, workers)
    return split_results(jobs, runs, out)


def prepare(jobs, params: Params, record_every: int | None, options: dict):
    """The checked batch of `simulate_many`: (jobs, runs, record_every, options). runs: (job index, seed
    index) of every run, in job order. A part of `runs` (simulate_runs) gives its runs what the whole batch
    gives them, bit for bit: the batch's own choices are made here, on all the jobs (the sensing path)."""
    check_vehicle(params)
    jobs = [_Job(j[0], j[1], [int(s) for s in j[2]], None if len(j) < 4 else _camera(j[3])) for j in jobs]
    for j in jobs:
        check_job(j.graph, params, j.method, j.seeds)
    if len({j.graph.n for j in jobs}) != 1:
        raise ParamError("all jobs of one batch must have the same number of drones")
    record_every = resolve_record_every(params, record_every)
    runs = [(ji, r) for ji, j in enumerate(jobs) for r in range(len(j.seeds))]
    if sensing_on(run_cameras(params, [j.sensor for j in jobs]), options.get("sensing")):
        options = dict(options, sensing=True)
    return jobs, runs, record_every, options


def warm_up(jobs=None, params: Params | None = None, options: dict | None = None) -> None:
    """Compile (or load from numba's cache) the kernels a batch of these jobs uses (no jobs: every kernel)."""
    TK.warm_up()
    CK.warm_up()
    EK.warm_up()
    GK.warm_up()
    MK.warm_up()
    QK.warm_up()
    if params is None or params.vehicle == "lag":
        VK.warm_up()
    if jobs is None or sensing_on(run_cameras(params, [j.sensor for j in jobs]), (options or {}).get("sensing")):
        SK.warm_up()


def deal(jobs, runs, parts: int) -> list[list[int]]:
    """Indices into `runs` of `parts` balanced parts: AS runs are the expensive ones, so AS and CLF runs
    are dealt round-robin."""
    order = sorted(range(len(runs)), key=lambda q: (jobs[runs[q][0]].method != "as", q))
    return [order[w::parts] for w in range(parts)]


def merge(parts, results, n_runs: int) -> dict:
    """The result dicts of the parts (deal) reassembled in run order."""
    out = {}
    for part, res in zip(parts, results):
        for key, val in res.items():
            if key == "t" or np.ndim(val) == 0:
                out[key] = val
                continue
            if key not in out:
                out[key] = np.zeros((n_runs,) + np.shape(val)[1:], dtype=np.asarray(val).dtype)
            out[key][part] = val
    return out


def _camera(sensor) -> SEN.Camera | None:
    if sensor is None or isinstance(sensor, SEN.Camera):
        return sensor
    return SEN.Camera(float(sensor[0]), float(sensor[1]))


def _parallel(jobs, runs, params, record_every, exact, progress, options, workers):
    import concurrent.futures as cf
    import multiprocessing as mp
    parts = deal(jobs, runs, workers)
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
    return merge(parts, results, len(runs))


def _worker(jobs, runs, params, record_every, exact, queue, options):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    prog = (lambda k: queue.put(k)) if queue is not None else None
    return simulate_runs(jobs, runs, params, record_every, exact, prog, options)


def split_results(jobs, runs, out) -> list[dict]:
    """The batch's result (runs in `runs` order) split into one result dict per job."""
    res = []
    for ji in range(len(jobs)):
        sel = np.array([q for q, (j, _) in enumerate(runs) if j == ji])
        d = {}
        for key, val in out.items():
            d[key] = val if (key == "t" or np.ndim(val) == 0) else val[sel]
        res.append(d)
    return res


def simulate_runs(jobs, runs, params: Params, record_every: int, exact: bool = False, progress=None,
                  options: dict | None = None) -> dict:
    """The runs `runs` (a part of prepare's) as one batch: their result arrays, in `runs` order."""
    options = {} if options is None else options
    # AS runs first, so that the AS and CLF subsets are slices (views) of the batch arrays
    order = sorted(range(len(runs)), key=lambda q: (jobs[runs[q][0]].method != "as", q))
    out = _simulate_sorted(jobs, [runs[q] for q in order], params, record_every, exact, progress, options)
    inv = np.argsort(order)
    return {k: (v if (k == "t" or np.ndim(v) == 0) else v[inv]) for k, v in out.items()}


def _simulate_sorted(jobs, runs, params: Params, record_every: int, exact: bool, progress, options) -> dict:
    sensors = [jobs[j].sensor for j, _ in runs]
    sim = BatchSim([jobs[j].graph for j, _ in runs], [jobs[j].method for j, _ in runs],
                   [jobs[j].seeds[r] for j, r in runs], params, record_every, exact,
                   sensors=None if all(x is None for x in sensors) else sensors, **options)
    last_report = 0
    for k in range(sim.steps):
        sim.step()
        if progress is not None and (k + 1 - last_report >= PROGRESS_EVERY):
            progress(k + 1 - last_report)
            last_report = k + 1
    out = sim.finish()
    if progress is not None and sim.steps - last_report > 0:
        progress(sim.steps - last_report)
    return out
