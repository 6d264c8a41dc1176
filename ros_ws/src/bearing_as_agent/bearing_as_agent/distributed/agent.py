"""One drone's controller: the paper's AS law (28) or CLF-only, as drone i can run it.

The Agent holds only drone i's state -- its estimate p_hat_i, its Gramian edge blocks W_ij (from its measured
bearings), its power-iteration vector x_i and lambda4 estimate, its consensus states, its last command --
and sees other drones only through NeighborMessages. The ROS node (agent_node.py) wraps exactly this class.

Control step t with R rounds (DistParams.rounds): the owner calls `step(measurements, inbox)` R times; each
call is one communication round, consumes the neighbours' messages of the previous round and returns
(command or None, message). The command comes with the last round. Round r of step t:
  r = 0:  take the measurements (bearings beta_ij(t), proximity, odometry v_i(t)); neighbours' p_hat_j(t);
          the observer step of t-1, taken with the command u_i(t-1), is corrected to the velocity the drone
          measured at the end of that step: p_hat_i(t) += dt (v_i(t) - u_i(t-1)) (eq. (8) integrates the
          measured velocity; with the integrator v_i(t) = u_i(t-1) and the correction is exactly 0).
  every r: power-iteration round on G(t) (power_iteration.py) and a consensus round on all channels.
  r = 0:  from v4_i, v4_j ~ (x_i - x_j) / sqrt(N q_c) (x of the same iterate; q_c the centred moment estimate)
          and d_hat_ij = max(|p_hat_j - p_hat_i|, d_min): g_i, c_i (core.active_sensing); a_i, b_i from
          the estimates for the formation task (below); this drone's inputs to the QP-sum consensus and, with
          the yaw-free task, to the consensus on (A, B, S).
  r = R-1: u_i from (28) with the consensus estimates of the sums (ratio of averages = ratio of sums,
          denominator floored at max(den_i / N, s_den_eps): _command), plus the rotating reference's feed-forward u_ff,i, the speed
          limit if any, the drone's own CBF filter over the drones it senses (core.cbf; with a vehicle with
          dynamics, lag or rotorpy, the braking-distance filter of core.vehicle_cbf for the lag of Params,
          from its odometry and the relative velocities in proximity); then the observer (8)
          and Gramian (9) Euler steps, so that the outgoing message carries p_hat_i(t+1).
Formation tasks (core/formation.py, docs/method.md "Formation tasks"):
  oriented, W = 0 (the paper's): a_i, b_i against p^d.
  rotating reference (rotation_rate W != 0): a_i, b_i against p^d(t) = R_z(W t) p^d, t = step * dt, and
          u_i = u_ff,i + v_i with u_ff,i = W e_z x R_z(W t)(p^d_i - pbar^d) (pbar^d: the desired centroid,
          fixed by the formation and given to the Agent) and v_i the QP/CLF law -- the centralized order.
  yaw-free: a_i, b_i = core.formation.yaw_free_terms_i against R_z(theta_i) p^d, theta_i from this drone's
          YawFit of its consensus estimates of avg(A, B, S) (theta* and the conditioning test are invariant
          to a common scale, so the averages serve as the sums). The fit of step t uses the estimates after
          the last round of step t-1 (they hold the inputs up to step t-1: a_i is needed before this step's
          consensus round, whose QP inputs it enters); step 0 has no estimate yet and uses theta = 0.
Sensing model (core/sensing.py; sensing_links.py; docs/ros.md, "Sensing constraints in the distributed system"), with a limited camera
(Params.sensing_limited) or `sensing=True`:
  r = 0:  the measurements hold only the neighbours sensed now (w_ij > 0), with their weights, and the drone's
          heading psi_i(t); its messages of step t share them (heading, seen ids, weights, bearings).
          AS: (g_i, h_i) = core.sensing.gradient_i over the links with a bearing now, with the neighbours'
          headings from their latest messages; c_i from g_i alone; omega_i = clip(k_psi h_i, +-yaw_rate_max).
          CLF (and AS with Params.yaw_law "centroid"): omega_i = core.sensing.centroid_yaw_rate_i of the
          neighbours' estimates.
  r = R-1: the observer and the Gramian use the blocks W_ij Pi_ij of sensing_links.SensingLinks (both ends the
          same pair of weights); a drone that senses nobody integrates its own motion only.
  `omega` holds the heading rate of the step just answered (the owner applies it: psi += dt omega).
  Without it (the default sensor) omega = 0 and every number is that of the model without headings.
Odometry missing for a step (Measurements.applied_velocity None): counted in `odometry_missing_steps`; the drone
assumes it flew its command u_i(t-1) -- the observer's step of t-1 stands uncorrected and the filter takes
v_i(t) = u_i(t-1) -- and never reuses an older odometry reading.
Determinism: neighbours are always processed in sorted-id order, everything is float64, and the only random
number (the initial x_i) comes from numpy's generator seeded with (seed, i).

Smooth AS law (Params.as_law "smooth"; docs/method.md, "Smooth active sensing"): the power iteration becomes the
orthogonal iteration on K = as_modes vectors (orthogonal_iteration.py; its first vector is the power iteration's,
float for float), and at r = 0 the direction comes from the smooth surrogate over the K Ritz pairs
(core.spectral_surrogate: g_i = sum_k pi_k grad_i lambda_k', with the camera model core.sensing.gradient_i with
weights pi_k), and the QP is the rate-bounded one (core.qp_clf.as_rate_terms, plain floats in fastmath), pulled
toward the drone's odometry v_i(t) (minus u_ff,i on the rotating task), the velocity the centralized engine uses.
The message layout then follows StateLayout(K, yaw_free) (messages.py): x carries 3K numbers and the consensus
list the channels below with the power iteration's five replaced by orthogonal_iteration.n_channels(K).

CONSENSUS_LAYOUT (the paper's law, K = 1: the first n numbers of the flat `consensus` list of every message: the
sender's estimates; n = consensus_channels(yaw_free): all N_CONSENSUS = 10 with the yaw-free task, the first 7
with the others)
    [0:3] avg(x)  [3] avg|x|^2  [4] avg x_i^T (G x)_i   (power_iteration.py)
    [5] avg num_i  [6] avg den_i   with AS:  num_i = k a_i^T H_i^-1 c_i + b_i,  den_i = a_i^T H_i^-1 a_i
                                   with CLF: num_i = b_i,                     den_i = |a_i|^2
    [7] avg A_i  [8] avg B_i  [9] avg S_i   yaw-free task only: core.formation.yaw_sums_i of the drone's edges
followed, for each neighbour j of the sender with j > sender (sorted), by the block [j, F_sender,j (K)]:
the cumulative edge flows of consensus.EdgeFlowConsensus (length K + (K + 1) * #higher-id neighbours).
Each channel's update reads only that channel, so carrying the yaw channels or not changes no other number.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..core import active_sensing, cbf, gramian, observer, vehicle_cbf
from ..core import formation as FT
from ..core import sensing as SE
from ..core import spectral_surrogate as SS
from ..core.params import METHODS, ParamError, Params
from . import fastmath as fm
from . import orthogonal_iteration as oi
from . import power_iteration as pi
from .config import DistParams
from .consensus import EdgeFlowConsensus, metropolis_weights
from .messages import Inbox, Measurements, NeighborMessage, StateLayout, all_finite
from .sensing_links import SensingLinks, blocks_step_weighted_i_fast, observer_rate_weighted_i_fast

CONSENSUS_LAYOUT = StateLayout(1, yaw_free=True).names()
N_CONSENSUS = len(CONSENSUS_LAYOUT)
CH_NUM, CH_DEN = CONSENSUS_LAYOUT.index("qp_num"), CONSENSUS_LAYOUT.index("qp_den")
CH_YAW = CONSENSUS_LAYOUT.index("yaw_A")      # yaw_A, yaw_B, yaw_S: the last three


def consensus_channels(yaw_free: bool) -> int:
    """The consensus channels a task's messages carry with the paper's law (CONSENSUS_LAYOUT[:n]): the
    yaw-free sums only with the yaw-free task."""
    return StateLayout(1, yaw_free).n_consensus


def state_layout(params: Params, method: str) -> StateLayout:
    """The run's message layout: K = as_modes vectors with the smooth AS law, 1 otherwise (CLF-only never
    reads the eigenvectors; the paper's AS law uses v4 only)."""
    smooth = method == "as" and params.as_law == "smooth"
    return StateLayout(int(params.as_modes) if smooth else 1, params.yaw_free)


class Agent:
    """Drone i's distributed controller; see the module docstring.

    Agent(i, neighbors, params, p_des_i, p_des_neighbors, p_hat0_i, method, n, rounds, seed, dist,
          neighbor_degrees, lap_bound, p_des_centroid)
    neighbor_degrees ({j: deg_j}) and lap_bound (>= largest Laplacian eigenvalue) are fixed by the graph;
    `make_agent(graph, i, ...)` computes them. Defaults: neighbours' degrees = own degree, lap_bound = 2(n-1).
    p_des_centroid (3,), the centroid of the whole desired formation, is needed by the rotating reference's
    feed-forward only (required when params.rotation_rate != 0). psi0: the initial heading (what the handshake
    carries); sensing: None = the sensing model iff params.sensing_limited, True forces it.
    """

    def __init__(self, i: int, neighbors: Sequence[int], params: Params, p_des_i, p_des_neighbors: dict,
                 p_hat0_i, method: str = "as", n: int | None = None, rounds: int | None = None, seed: int = 0,
                 dist: DistParams | None = None, neighbor_degrees: dict | None = None,
                 lap_bound: float | None = None, p_des_centroid=None, psi0: float = 0.0,
                 sensing: bool | None = None):
        if method not in METHODS:
            raise ParamError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.i = int(i)
        self.nbrs = tuple(sorted(int(j) for j in neighbors))
        if not self.nbrs or self.i in self.nbrs or len(set(self.nbrs)) != len(self.nbrs):
            raise ParamError(f"drone {i}: neighbours must be distinct other drones, got {list(neighbors)}")
        self.params = params
        self.n = int(params.n if n is None else n)
        dist = DistParams() if dist is None else dist
        if rounds is not None:
            dist = dist.replace(rounds=int(rounds))
        self.dist = dist
        self.method = method
        self.R = self.dist.rounds
        deg = len(self.nbrs)
        ndeg = [deg if neighbor_degrees is None else int(neighbor_degrees[j]) for j in self.nbrs]
        self.weights = metropolis_weights(deg, ndeg, self.dist.cons_eps)
        self.lap_bound = float(2 * (self.n - 1) if lap_bound is None else lap_bound)
        self.p_des_i = np.asarray(p_des_i, dtype=float).reshape(3).tolist()
        self.p_des_nbrs = [np.asarray(p_des_neighbors[j], dtype=float).reshape(3).tolist() for j in self.nbrs]
        self.p_hat = np.asarray(p_hat0_i, dtype=float).reshape(3).tolist()
        # formation task: the yaw-free fit, or the rotating reference's rate and centred p^d_i
        self.yaw_free = params.yaw_free
        self.rot_W = float(params.rotation_rate)
        self._rel_des = np.array([[self.p_des_i[c] - d[c] for c in range(3)] for d in self.p_des_nbrs])
        self.yaw_fit = FT.YawFit(0.0) if self.yaw_free else None
        self.theta = 0.0                   # orientation of the desired formation used at this step
        self._fit_prev = None              # the yaw fit of the previous step (the smooth law extrapolates it)
        # this drone's inputs (A_i, B_i, S_i) to the consensus; no such channels with the other tasks
        self._yaw_raw = [0.0, 0.0, 0.0] if self.yaw_free else []
        self.smooth = method == "as" and params.as_law == "smooth"
        self.layout = state_layout(params, method)
        self.n_consensus = self.layout.n_consensus
        self._qp_ch = self.layout.qp
        self._yaw_ch = self.layout.yaw
        self._u_ff = None
        if self.rot_W != 0.0:
            if p_des_centroid is None:
                raise ParamError(f"drone {i}: the rotating reference (rotation_rate {self.rot_W:g}) needs the "
                                 f"centroid of the desired formation (p_des_centroid)")
            cen = np.asarray(p_des_centroid, dtype=float).reshape(3)
            self._p_des_centred = [self.p_des_i[c] - float(cen[c]) for c in range(3)]
        # Gramian edge blocks W_ij (6 floats, sym6), W(0) = g0 I3, and the common bound w_bar >= |W_ij|.
        g0 = float(params.g0)
        self.W = [[g0, 0.0, 0.0, g0, 0.0, g0] for _ in self.nbrs]
        self.w_bar = g0
        rng = np.random.default_rng([int(seed), self.i])
        if self.smooth:
            self.pi = oi.OrthogonalIterationState(rng.normal(size=self.layout.x_len), self.layout.modes)
        else:
            self.pi = pi.PowerIterationState(rng.normal(size=3))
        self._ritz = None                  # (theta, Z) of this step (smooth law)
        self.r_qp = [0.0, 0.0]
        self.z_qp = [0.0, 0.0]
        self._qp_raw = [0.0, 0.0]
        self.cons = EdgeFlowConsensus(self.i, self.nbrs, self.weights,
                                      self.pi.initial_inputs() + self.r_qp + self._yaw_raw)
        self.inbox = Inbox(self.i, self.nbrs, self.n_consensus, self.dist.silent_steps, self.layout.x_len)
        self.t = 0                         # control step being processed
        self.r = 0                         # next round within it
        self.last_tag = (0, 0)             # tag of the last message this agent sent
        self.u_cmd = [0.0, 0.0, 0.0]       # last command (what the agent believes it flew)
        self.c = (0.0, 0.0, 0.0)
        self._Hc = self._Ha = self._a = (0.0, 0.0, 0.0)       # smooth law: _Hc holds H^-1 q
        self._beta = None
        self._p_hat_nbrs = None
        self._prox = np.zeros((0, 3))
        self._prox_l = []
        self.cbf_active_steps = 0
        self.cbf_active_last = False
        self.cbf_infeasible_steps = 0
        self.speed_limited_steps = 0
        self.odometry_missing_steps = 0    # steps without odometry (the drone assumed it flew its command)
        safety = vehicle_cbf.filter_model(params)
        self.lag = None if params.vehicle == "integrator" else safety   # the vehicle filter's model
        self.d_filter = vehicle_cbf.filter_distance(params)               # and the distance it keeps
        self.v_meas = [0.0, 0.0, 0.0]      # odometry v_i(t) of the current step
        self.started = False
        self.p_hat_used = list(self.p_hat)
        if sensing is False and params.sensing_limited:
            raise ParamError(f"drone {i}: the sensing model cannot be turned off with fov {params.fov:g} and "
                             f"sensing_range {params.sensing_range:g}")
        self.sensing = params.sensing_limited if sensing is None else bool(sensing)
        self.camera = SE.Camera(params.fov, params.sensing_range)
        self.links = SensingLinks(self.i, self.nbrs) if self.sensing else None
        self.psi = float(psi0)             # heading psi_i of the step being processed (measured)
        self.omega = 0.0                   # heading rate of the last answered step
        self.h = 0.0                       # heading part h_i of the sensing gradient (AS)
        self._nb = None

    # ----------------------------------------------------------------------------------------- messages
    def _x_out(self) -> tuple:
        return tuple(self.pi.flat()) if self.smooth else tuple(self.pi.x)

    def _message(self, step: int, rnd: int) -> NeighborMessage:
        self.last_tag = (step, rnd)
        if self.links is not None and rnd >= 1:
            ids, ws, bs = self.links.shared()
            return NeighborMessage(sender=self.i, step=step, round=rnd, p_hat=tuple(self.p_hat),
                                   x=self._x_out(), consensus=tuple(self.cons.payload()), heading=self.psi,
                                   seen_ids=ids, seen_weights=ws, seen_bearings=bs)
        # positional, in the order of the fields: keyword arguments cost a third of the call (every round)
        return NeighborMessage(self.i, step, rnd, tuple(self.p_hat), self._x_out(), tuple(self.cons.payload()),
                               self.psi)

    def initial_message(self) -> NeighborMessage:
        """The message sent once before step 0 (step 0, round 0): p_hat_i(0), x_i(0), consensus(0)."""
        self.started = True
        return self._message(0, 0)

    def _neighbor_values(self):
        """Latest accepted message per neighbour (held if nothing new arrived), in sorted-id order; sets
        self._ages ({j: rounds older than the previous round}, empty when all are fresh)."""
        out = []
        latest = self.inbox.latest
        ages = {}
        for j in self.nbrs:
            m = latest.get(j)
            if m is None:
                raise RuntimeError(f"drone {self.i}: no message from neighbour {j} yet "
                                   f"(send initial_message() to every agent before step 0)")
            age = (self.last_tag[0] - int(m.step)) * self.R + self.last_tag[1] - int(m.round)
            if age > 0:                      # older than the previous round (held or late); < 0: ahead
                self.inbox.stale_uses += 1
                ages[j] = age
            out.append(m)
        self._ages = ages
        return out

    # ---------------------------------------------------------------------------------------- estimates
    @property
    def z(self) -> list:
        """This drone's consensus estimates (CONSENSUS_LAYOUT)."""
        return self.cons.z

    def _ritz_now(self):
        """The smooth law's Ritz pairs from the current estimates, bounded by lambda_max(G) <= w_bar lap_bound."""
        return oi.ritz(self.cons.z, self.layout.modes, self.w_bar * self.lap_bound)

    @property
    def lambda4_hat(self) -> float:
        if self.smooth:
            rz = self._ritz_now()
            return math.nan if rz is None else float(rz[0][0])
        return pi.rayleigh(self.cons.z)

    @property
    def lambdas_hat(self) -> list:
        """The Ritz values theta_1..theta_k (k <= K healthy columns) of the smooth law; [lambda4_hat] otherwise."""
        if self.smooth:
            rz = self._ritz_now()
            return [] if rz is None else [float(v) for v in rz[0]]
        return [self.lambda4_hat]

    @property
    def v4_hat(self) -> list:
        """This drone's block of the unit v4 estimate (for monitoring)."""
        if self.smooth:
            rz = self._ritz_now()
            return [0.0, 0.0, 0.0] if rz is None else self.pi.eigvecs(self.cons.z, rz[1], self.n)[:, 0].tolist()
        return pi.v4_estimate(self.pi.x_used, self.cons.z, self.n)

    @property
    def sums_hat(self) -> tuple:
        """Consensus estimates of (S_num, S_den) = N * averages."""
        return self.n * self.z_qp[0], self.n * self.z_qp[1]

    @property
    def yaw_sums_hat(self) -> tuple:
        """Consensus estimates of the yaw-free sums (A, B, S) = N * averages (zeros with the other tasks)."""
        if not self.yaw_free:
            return 0.0, 0.0, 0.0
        z, y = self.cons.z, self._yaw_ch
        return self.n * z[y], self.n * z[y + 1], self.n * z[y + 2]

    @property
    def yaw_held_count(self) -> int:
        """Steps at which this drone's yaw fit was ill-conditioned and held theta (0 for other tasks)."""
        return 0 if self.yaw_fit is None else int(self.yaw_fit.held_count)

    def silent_neighbors(self) -> list:
        return self.inbox.silent(self.t)

    # --------------------------------------------------------------------------------------------- step
    def step(self, measurements: Measurements | None, inbox, window_step: int | None = None) -> tuple:
        """One communication round (see module docstring). `measurements` is required on the first round of
        a control step and ignored on the others; `inbox` is an iterable of NeighborMessages (any order).
        `window_step`: the origin of the Inbox's step window (messages.WINDOW_STEPS), default this drone's own
        step count. A realtime node gives its clock's step (protocol.Realtime.current_step): there drones
        that skipped different numbers of steps count differently, and a neighbour that skipped fewer would
        look ahead of the window. Returns (command (3,) ndarray on the last round else None,
        NeighborMessage)."""
        if not self.started:
            raise RuntimeError(f"drone {self.i}: initial_message() must be sent before the first step")
        self.inbox.at(self.t if window_step is None else max(self.t, int(window_step)))
        self.inbox.accept(inbox)
        if self.r == 0:
            self._begin(measurements)
        nb = self._neighbor_values()
        self._nb = nb
        if self.r == 0:
            self._p_hat_nbrs = [m.p_hat for m in nb]
        r_pi = self.pi.inputs([m.x for m in nb], self.W)
        if self.r == 0:
            self._qp_raw = self._qp_inputs(nb)
        tau = self.dist.qp_filter
        if tau > 0.0:
            # low-pass this drone's own inputs (time constant tau rounds) so that a jump of den_i (c_i
            # rotating relative to a_i swings it by 1/eta) reaches every drone's estimate at a similar time
            f = 1.0 / (1.0 + tau)
            r_qp = [ro + f * (rw - ro) for ro, rw in zip(self.r_qp, self._qp_raw)]
        else:
            r_qp = self._qp_raw
        self.r_qp = r_qp
        z = self.cons.round(r_pi + r_qp + self._yaw_raw, {m.sender: m.consensus for m in nb},
                            self.dist.cons_leak, self._ages)
        self.z_qp = z[self._qp_ch:self._qp_ch + 2]
        self.pi.update(z, self.dist.pi_step / (self.w_bar * self.lap_bound), self.dist.pi_k1, self.dist.pi_k3)
        t, rnd = self.t, self.r
        if rnd < self.R - 1:
            self.r += 1
            return None, self._message(t, rnd + 1)
        u = self._command()
        self._integrate(u)
        self.r = 0
        self.t += 1
        return np.array(u), self._message(t, rnd + 1)

    def _begin(self, m: Measurements) -> None:
        if m is None:
            raise ValueError(f"drone {self.i}: measurements are required on the first round of step {self.t}")
        nid = m.neighbor_ids
        # the sorted neighbour tuple itself (what the World and the ROS node give) needs no conversion
        ids = self.nbrs if type(nid) is tuple and nid == self.nbrs else tuple(int(j) for j in nid)
        if ids != self.nbrs and not (self.sensing and _sorted_subset(ids, self.nbrs)):
            raise ValueError(f"drone {self.i}: bearings for neighbours {list(m.neighbor_ids)}, "
                             f"expected {list(self.nbrs)}{' or a sorted subset' if self.sensing else ''}")
        beta = float_rows(m.bearings, len(ids))
        odometry = m.applied_velocity is not None
        if odometry:
            u_applied = float_vector(m.applied_velocity)
        else:      # missing: counted; the drone assumes it flew its command (module docstring)
            self.odometry_missing_steps += 1
            u_applied = list(self.u_cmd)
        prox = m.prox_rel
        if _float_lists(prox):       # the in-process World's lists: the array only if a filter needs it
            prox_l, prox = prox, None
        else:
            if not (type(prox) is np.ndarray and prox.dtype is _F64 and prox.ndim == 2 and prox.shape[1] == 3):
                prox = np.asarray(prox, dtype=float).reshape(-1, 3)
            prox_l = prox.tolist()
        # one sum of every number (a NaN/inf anywhere makes it non-finite); only if it is not, each one, so that
        # finite numbers whose sum overflows are not taken for non-finite ones
        if not math.isfinite(sum(u_applied) + sum(map(sum, beta)) + sum(map(sum, prox_l))) and not (
                all_finite(u_applied) and all(map(all_finite, beta)) and all(map(all_finite, prox_l))):
            raise ValueError(f"drone {self.i}: non-finite measurement at step {self.t}")
        if self.lag is not None:
            self._prox_rel_v = self._relative_velocities(m, len(prox_l))
        # The observer step of t-1 used the command; correct it to the velocity the drone measured.
        if self.t > 0 and odometry:
            dt = self.params.dt
            ph, uc = self.p_hat, self.u_cmd
            self.p_hat = [ph[0] + dt * (u_applied[0] - uc[0]), ph[1] + dt * (u_applied[1] - uc[1]),
                          ph[2] + dt * (u_applied[2] - uc[2])]
        self.v_meas = u_applied
        if self.sensing:
            w = np.ones(len(ids)) if m.weights is None else np.asarray(m.weights, dtype=float).reshape(len(ids))
            psi = float(m.heading)
            if not (math.isfinite(psi) and np.all(np.isfinite(w))):
                raise ValueError(f"drone {self.i}: non-finite heading or weight at step {self.t}")
            self.links.measure(self.t, ids, beta, w.tolist())
            self.psi = psi
        self._beta = beta
        self._prox = prox
        self._prox_l = prox_l
        self.p_hat_used = list(self.p_hat)     # p_hat_i(t): the estimate of this step (for metrics at t)

    def _relative_velocities(self, m: Measurements, count: int) -> np.ndarray:
        """v_j - v_i (count, 3) of the drones in proximity, required by the vehicle's safety filter."""
        if m.prox_rel_v is None:
            if count == 0:
                return np.zeros((0, 3))
            raise ValueError(f"drone {self.i}: vehicle {self.params.vehicle!r} needs the relative velocities of "
                             f"the drones in proximity (Measurements.prox_rel_v) at step {self.t}")
        rel_v = np.asarray(m.prox_rel_v, dtype=float).reshape(-1, 3)
        if len(rel_v) != count or not np.all(np.isfinite(rel_v)):
            raise ValueError(f"drone {self.i}: {len(rel_v)} relative velocities for {count} drones in proximity, "
                             f"or a non-finite one, at step {self.t}")
        return rel_v

    def _formation_terms(self) -> tuple:
        """(a_i, b_i) of the formation task at this step (module docstring); sets theta and the yaw-free
        consensus inputs, or the rotating reference's feed-forward."""
        p = self.params
        if self.yaw_free:
            rel_hat = np.array([[self.p_hat[c] - q[c] for c in range(3)] for q in self._p_hat_nbrs])
            A, B, S = FT.yaw_sums_i(rel_hat, self._rel_des)
            self._yaw_raw = [float(A), float(B), float(S)]
            if self.t > 0:               # step 0: the estimates have seen no input yet (theta = 0)
                z, y = self.cons.z, self._yaw_ch
                fit = float(self.yaw_fit.step(z[y], z[y + 1], z[y + 2]))
                if self.smooth and self._fit_prev is not None:
                    # the fit holds the sums of step t-1: extrapolate its turn by one step. Measured on rbr, the
                    # one-step lag alone takes the estimation error from 0.006 to 0.053 m; the extrapolated fit
                    # gives 0.006, the centralized engine 0.0035 (results.md, "The smooth law: the distributed gap")
                    self.theta = fit + math.remainder(fit - self._fit_prev, 2.0 * math.pi)
                else:
                    self.theta = fit
                self._fit_prev = fit
            a, b = FT.yaw_free_terms_i(rel_hat, self._rel_des, self.theta, p.gamma)
            return (float(a[0]), float(a[1]), float(a[2])), float(b)
        if self.rot_W != 0.0:
            # p^d(t) = R_z(W t) p^d for this drone and its neighbours, and u_ff,i (core.formation.feedforward)
            self.theta = self.rot_W * self.t * p.dt
            cs, sn = math.cos(self.theta), math.sin(self.theta)

            def rot(v):
                return (cs * v[0] - sn * v[1], sn * v[0] + cs * v[1], v[2])
            q = rot(self._p_des_centred)
            self._u_ff = (-self.rot_W * q[1], self.rot_W * q[0], 0.0)
            return fm.formation_terms(self.p_hat, rot(self.p_des_i), self._p_hat_nbrs,
                                      [rot(d) for d in self.p_des_nbrs], p.gamma)
        return fm.formation_terms(self.p_hat, self.p_des_i, self._p_hat_nbrs, self.p_des_nbrs, p.gamma)

    def _qp_inputs(self, nb) -> list:
        """c_i, a_i, b_i and this drone's inputs to the QP-sum consensus (channels 5, 6), with the plain-float
        forms of core.active_sensing.gradient_i/direction (direction_i_fast) and of
        core.qp_clf.formation_terms_i/as_terms (fastmath.py); each is tested against its plain formula."""
        p = self.params
        a, b = self._formation_terms()
        self._a = a
        centroid_law = self.sensing and (self.method == "clf" or p.yaw_law == "centroid")
        if centroid_law:
            self.omega = float(SE.centroid_yaw_rate_i(np.array(self.p_hat), np.array(self._p_hat_nbrs),
                                                      self.psi, p.k_psi, p.yaw_rate_max))
        if self.method == "clf":
            return [b, a[0] * a[0] + a[1] * a[1] + a[2] * a[2]]
        if self.smooth:
            return self._smooth_inputs(nb, a, b, centroid_law)
        q = pi.centred_moment(self.cons.z)
        if self.sensing:
            self.c, self.h = self._sensing_direction(nb, q)
            if not centroid_law:
                self.omega = float(SE.heading_command(self.h, p.k_psi, p.yaw_rate_max))
        elif q > 0.0:
            # v4_i - v4_j = (x_i - x_j) / sqrt(N q_c): one normalisation (this drone's) for both ends
            scale_v = 1.0 / math.sqrt(self.n * q)
            self.c, _, _ = active_sensing.direction_i_fast(self.pi.x_used, [m.x for m in nb], scale_v, self._beta,
                                                           self.p_hat, self._p_hat_nbrs, p.d_min, p.grad_eps)
        else:
            self.c = (0.0, 0.0, 0.0)
        Hc, Ha, num, den = fm.as_terms(a, b, self.c, p.k, p.eta)
        self._Hc, self._Ha = Hc, Ha
        return [num, den]

    def _smooth_inputs(self, nb, a, b, centroid_law: bool) -> list:
        """The smooth law's c_i (surrogate over the Ritz pairs) and its rate-bounded QP inputs (module docstring)."""
        p = self.params
        K = self.layout.modes
        self._ritz = rz = self._ritz_now()
        if rz is None:                 # no positive Ritz value yet (consensus transient): nothing to steer for
            self.c, self.h = (0.0, 0.0, 0.0), 0.0
        else:
            theta, Z = rz
            _, weights = SS.surrogate_weights(theta, p.as_power)
            vd = self.pi.eigvec_differences([m.x for m in nb], Z, self.n)        # (J, 3, k)
            if self.sensing:
                self.c, self.h = self._sensing_direction(nb, 1.0, vd, weights)
            else:
                ph = self.p_hat
                d_hat = np.array([math.sqrt((q[0] - ph[0]) ** 2 + (q[1] - ph[1]) ** 2 + (q[2] - ph[2]) ** 2)
                                  for q in self._p_hat_nbrs])
                g, scale = active_sensing.gradient_i(vd, np.array(self._beta), d_hat, p.d_min, weights=weights)
                c = active_sensing.direction(g, scale, p.grad_eps)
                self.c = (float(c[0]), float(c[1]), float(c[2]))
        if self.sensing and not centroid_law:
            self.omega = float(SE.heading_command(self.h, p.k_psi, p.yaw_rate_max))
        v = self.v_meas if self._u_ff is None else [self.v_meas[c] - self._u_ff[c] for c in range(3)]
        Hq, Ha, num, den = fm.as_rate_terms(a, b, self.c, v, p.k, p.eta, p.as_rate_weight)
        self._Hc, self._Ha = Hq, Ha
        return [num, den]

    def _sensing_direction(self, nb, q: float, vdiff=None, weights=None) -> tuple:
        """(c_i, h_i) from core.sensing.gradient_i over the links with a bearing now (sensing_links.py), the
        neighbours' latest headings, v4_i - v4_j = (x_i - x_j) / sqrt(N q_c); c_i normalised from g_i alone."""
        p = self.params
        if q <= 0.0:
            return (0.0, 0.0, 0.0), 0.0
        if vdiff is None:
            scale_v = 1.0 / math.sqrt(self.n * q)
            xi = self.pi.x_used
        ph = self.p_hat
        vd, bt, dh, pj = [], [], [], []
        for a, m in enumerate(nb):
            b = self.links.gradient_bearing(a, m)
            if b is None:
                continue
            if vdiff is not None:          # smooth law: the K Ritz vectors' differences, weighted by pi_k
                vd.append(vdiff[a])
            else:
                vd.append([(xi[c] - float(m.x[c])) * scale_v for c in range(3)])
            bt.append(b)
            qj = self._p_hat_nbrs[a]
            # products, not ** 2: Python's float pow and numpy's square may round differently, and the values
            # are floats in process but numpy scalars after the wire
            e0, e1, e2 = float(qj[0]) - ph[0], float(qj[1]) - ph[1], float(qj[2]) - ph[2]
            dh.append(math.sqrt(e0 * e0 + e1 * e1 + e2 * e2))
            pj.append(float(m.heading))
        if not vd:                  # nobody in view at either end: no information to steer for
            return (0.0, 0.0, 0.0), 0.0
        g, h, scale = SE.gradient_i(np.array(vd), np.array(bt), np.array(dh), self.psi, np.array(pj), self.camera,
                                    p.d_min, weights=weights)
        c = active_sensing.direction(g, scale, p.grad_eps)
        return (float(c[0]), float(c[1]), float(c[2])), float(h)

    def _command(self):
        """u_i from (28) / CLF-only with the consensus averages of the sums: lambda = core.qp_clf.multiplier
        (its plain-float form fastmath.multiplier) of avg(num) and the denominator floored twice, at den_i / N
        and at s_den_eps; then u_i = k H_i^-1 c_i - lambda H_i^-1 a_i (AS) or -lambda a_i (CLF-only), plus
        u_ff,i (rotating reference), speed limit, then the drone's own CBF filter -- the order of the
        centralized engine."""
        p = self.params
        num, den = self.z_qp
        # avg(den) >= den_i / N since every den_j >= 0 (H_j^-1 > 0): a local, exact lower bound that keeps a
        # lagging consensus estimate from dividing by ~0 while the inputs jump (measured: without it one round
        # per step diverges under AS, whose den_i carry the 1/eta = 100 amplification).
        lam = fm.multiplier(num, max(den, self._qp_raw[1] / self.n), self.dist.s_den_eps)
        if self.method == "clf":
            a = self._a
            u = [-lam * a[0], -lam * a[1], -lam * a[2]]
        elif self.smooth:
            Hq, Ha = self._Hc, self._Ha
            u = [Hq[c] - lam * Ha[c] for c in range(3)]
        else:
            Hc, Ha, k = self._Hc, self._Ha, p.k
            u = [k * Hc[c] - lam * Ha[c] for c in range(3)]
        if self._u_ff is not None:   # the QP/CLF law acts on v = u - u_ff (V' = sum a_i^T v_i)
            u = [u[c] + self._u_ff[c] for c in range(3)]
        if p.u_max > 0.0:
            s = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            if s > p.u_max:
                u = [v * (p.u_max / s) for v in u]
                self.speed_limited_steps += 1
        self.cbf_active_last = False
        if p.cbf and self._prox_l and self.lag is not None:
            uf, active, infeasible = vehicle_cbf.lag_filter_i(self.lag, np.array(u)[None], np.array(self.v_meas)[None],
                                                              self._prox_array()[None], self._prox_rel_v[None],
                                                              self.d_filter, p.gamma_c, p.dt)
            u = uf[0].tolist()
            self.cbf_active_last = bool(active[0])
            self.cbf_active_steps += int(self.cbf_active_last)
            self.cbf_infeasible_steps += int(infeasible[0])
        elif p.cbf and self._prox_l and cbf.violated_i_fast(u, self._prox_l, p.d_safe, p.gamma_c):
            fast = cbf.cbf_filter_i_fast(u, self._prox_l, p.d_safe, p.gamma_c)   # its common case, or None
            if fast is None:
                uf, active, infeasible = cbf.cbf_filter_i(np.array(u), self._prox_array(), p.d_safe, p.gamma_c)
                fast = np.asarray(uf, dtype=float).reshape(3).tolist(), bool(np.any(active)), bool(np.any(infeasible))
            u, self.cbf_active_last, infeasible = fast
            self.cbf_active_steps += int(self.cbf_active_last)
            self.cbf_infeasible_steps += int(infeasible)
        return u

    def _prox_array(self) -> np.ndarray:
        """The relative positions in proximity (P, 3) (made from the lists when they came as lists)."""
        if self._prox is None:
            self._prox = np.array(self._prox_l).reshape(-1, 3)
        return self._prox

    def _integrate(self, u) -> None:
        """Observer (8) and Gramian (9) Euler steps for t -> t+1 with the measured bearings of step t."""
        p = self.params
        dt = p.dt
        if self.sensing:
            Wk, beta = self.links.blocks(self._nb)
            rate = observer_rate_weighted_i_fast(self.p_hat, self._p_hat_nbrs, beta, Wk, u, p.k_e)
            self.W = blocks_step_weighted_i_fast(self.W, beta, Wk, p.rho, dt)
        else:
            rate = observer.observer_rate_i_fast(self.p_hat, self._p_hat_nbrs, self._beta, u, p.k_e)
            self.W = gramian.blocks_step_i_fast(self.W, self._beta, p.rho, dt)
        self.p_hat = [self.p_hat[c] + dt * rate[c] for c in range(3)]
        self.w_bar = pi.w_bar_next(self.w_bar, p.rho, dt)
        self.u_cmd = u


_F64 = np.dtype(np.float64)


def float_rows(a, k: int) -> list:
    """np.asarray(a, dtype=float).reshape(k, 3).tolist(), the (k, 3) float64 array that the World and the ROS
    node deliver, or k lists of 3 floats (the in-process World's), taken as they are (the same lists, number
    for number; test_distributed_agent_fastpath.py)."""
    if type(a) is np.ndarray and a.dtype is _F64 and a.shape == (k, 3):
        return a.tolist()
    if type(a) is list and len(a) == k and _float_lists(a):
        return a
    return np.asarray(a, dtype=float).reshape(k, 3).tolist()


def float_vector(a) -> list:
    """np.asarray(a, dtype=float).reshape(3).tolist(), a (3,) float64 array or a list of 3 floats taken as
    it is."""
    if type(a) is np.ndarray and a.dtype is _F64 and a.shape == (3,):
        return a.tolist()
    if type(a) is list and len(a) == 3 and type(a[0]) is float and type(a[1]) is float and type(a[2]) is float:
        return a
    return np.asarray(a, dtype=float).reshape(3).tolist()


def _float_lists(a) -> bool:
    """a is a list of lists of 3 Python floats (what np.asarray(a, dtype=float).reshape(-1, 3).tolist() would
    give back unchanged)."""
    if type(a) is not list:
        return False
    for r in a:
        if type(r) is not list or len(r) != 3:
            return False
        x, y, z = r
        if type(x) is not float or type(y) is not float or type(z) is not float:
            return False
    return True


def _sorted_subset(ids: tuple, nbrs: tuple) -> bool:
    return list(ids) == sorted(set(ids)) and set(ids) <= set(nbrs)


def make_agent(graph, i: int, params: Params, p_hat0_i, method: str = "as", dist: DistParams | None = None,
               seed: int = 0, p_des=None, psi0: float = 0.0, sensing: bool | None = None) -> Agent:
    """Drone i's Agent for a fixed graph: neighbours, their degrees and the Laplacian bound from the graph,
    the desired formation from core.scenario (circle) unless `p_des` (N, 3) is given (checked against the
    formation task: core.formation.check_formation_task) and its centroid."""
    from ..core.scenario import desired_formation
    p_des = desired_formation(params) if p_des is None else np.asarray(p_des, float)
    FT.check_formation_task(params, p_des)
    nbrs = list(graph.neighbors[i])
    deg = [len(nb) for nb in graph.neighbors]
    return Agent(i, nbrs, params, p_des[i], {j: p_des[j] for j in nbrs}, p_hat0_i, method=method, n=graph.n,
                 seed=seed, dist=dist, neighbor_degrees={j: deg[j] for j in nbrs},
                 lap_bound=pi.lap_bound(deg, graph.edges), p_des_centroid=p_des.mean(axis=0), psi0=psi0,
                 sensing=sensing)
