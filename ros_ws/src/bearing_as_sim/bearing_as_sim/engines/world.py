"""The physical world of the distributed backends: true positions, what each drone's sensors measure, and the
exact metrics (docs/DESIGN.md, "World contract"). The in-process network (engines/distributed.py) and the ROS
simulator node (ros/sim_node.py) both drive this class, so lockstep over DDS reproduces the in-process run.

Conventions are those of the centralized simulator (centralized.py), step for step:
- measurements at step t are taken at p(t): bearings beta_ij to the graph neighbours (sorted by id; with
  `bearing_noise` > 0 the same noisy edge bearings as the centralized run of that seed, beta_ji = -beta_ij),
  the relative positions p_j - p_i of every drone closer than r_prox, and the drone's odometry: its flown
  velocity v_i(t) (with the integrator, the velocity applied in step t-1), and with another vehicle the
  relative velocities v_j - v_i of the drones in proximity (the vehicle's safety filter needs them);
- `step(u)` flies the vehicle (below) and integrates the exact Gramian W += dt (-rho W + Pi(measured, t));
- `metrics(p_hat)`: lambda4, lambda5 of that Gramian (exact eigh off the translations), the estimation error
  for the agents' estimates and the formation error. The eigh of the 3N x 3N Gramian is O(N^3) (docs/performance.md, "Scaling with N":
  about 24 ms at N = 112), so callers take metrics only at recorded steps; `spectrum()` caches it per step.

Sensing model (core/sensing.py; docs/ros.md, "Sensing constraints in the distributed system"). The graph is the set of candidate links. Each
drone has a heading psi_i (initial: core.sensing.initial_headings of Params.initial_heading at the initial
estimates, as the centralized engine), integrated by `step(u, omega)` as psi <- wrap(psi + dt omega). With a
limited camera (Params.sensing_limited, or `sensing=True`) the weights w_ij = sigma_r(d_ij) sigma_f(a(psi_i) .
beta_ij) of step t are computed from the true p(t), psi(t); drone i is given only the measurements with
w_ij > 0, with their weights; the exact Gramian integrates the blocks 1/2 (w_ij Pi_ij + w_ji Pi_ji)
(core.sensing.weighted_blocks) and the metrics add the sensing framework (sensing_edges, sensing_rigid).
With the paper's sensor (the default) every weight is 1 and none of this is computed: the bypass keeps every
number bit-identical to the model without headings.

Vehicle (Params.vehicle; docs/method.md, "Vehicle models"): "integrator" steps p += dt u, v = u (explicit
Euler, as the centralized engine); "lag" the exact zero-order-hold step of core.vehicle.Lag, the centralized
engine's; "rotorpy" one RotorPy Crazyflie per drone (core.rotorpy_vehicle.RotorPyFleet: position, velocity and,
with the sensing model, the yaw come from the quadrotor, which tracks the heading rate omega). All start at rest.
`odometry(i)` is what a drone's odometry reports at step t: (p_i, v_i, psi_i, psi_i'), the last the heading
rate flown over the step that led to t (the wrapped heading change over dt; 0 at t = 0). The run's separation,
`min_distance` and `below_ds_steps` (states with a pair closer than d_safe), is tracked at every state t = 0..T,
the flown acceleration |v_i(t + dt) - v_i(t)| / dt at every step (accel_peak; accel_mean()) and the flown
speed's peak (speed_peak).
"""
from __future__ import annotations

import functools
import math

import numpy as np

from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core import sensing as SE
from bearing_as_agent.core.formation import check_formation_task
from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import desired_formation, initial_conditions
from bearing_as_agent.core.vehicle import make_vehicle
from bearing_as_agent.distributed.messages import Measurements

from bearing_as_sim.engines.noise import BearingNoise


class World:
    """World(graph, params, seed): run `seed`'s initial conditions (core.scenario), advanced by `step`."""

    def __init__(self, graph: Graph, params: Params, seed: int, p_des=None, sensing: bool | None = None):
        """`sensing`: None = the sensing model iff params.sensing_limited; True forces it (also at F = 360,
        R_s = 0, where it must reproduce the bypass); False is refused with a limited camera."""
        if graph.n != params.n:
            raise ParamError(f"graph '{graph.name}' has {graph.n} drones but params.n = {params.n}")
        self.graph, self.params, self.seed = graph, params, int(seed)
        self.n = graph.n
        self.p0, self.p_hat0 = initial_conditions(self.seed, params)
        self.p = self.p0.copy()
        self.p_des = desired_formation(params) if p_des is None else np.asarray(p_des)
        check_formation_task(params, self.p_des)
        self.edges = graph.edges
        self._edges_list = [(int(i), int(j)) for i, j in self.edges]
        self._W = GR.initial_blocks(graph.m, params.g0)
        self._Wl = None                    # the Gramian's blocks as lists of 9 floats (plain-Python step)
        self.v = np.zeros((self.n, 3))     # flown velocities (odometry); at rest at t = 0
        self.yaw_rate = np.zeros(self.n)   # heading rates flown over the last step (odometry); 0 at t = 0
        self.steps_done = 0
        # (edge index, sign) of each drone's neighbours in sorted order: beta_ij = sign * beta_edge
        index = {(int(i), int(j)): k for k, (i, j) in enumerate(self.edges)}
        self._nbr_edges = []
        for i in range(self.n):
            rows = [(index[(min(i, j), max(i, j))], 1.0 if i < j else -1.0) for j in graph.neighbors[i]]
            self._nbr_edges.append((np.array([k for k, _ in rows]), np.array([s for _, s in rows])[:, None]))
        self._nbr_edges_list = [(k.tolist(), s[:, 0].tolist()) for k, s in self._nbr_edges]
        self._nbr_ids = [tuple(int(j) for j in graph.neighbors[i]) for i in range(self.n)]
        self._noise = None
        if params.bearing_noise > 0:   # the centralized run's noise stream, so both backends see the same
            self._noise = BearingNoise([self.seed], self.n, self.edges, params.bearing_noise)
        self._cache_step = -1
        self._spectrum_step = -1
        if sensing is False and params.sensing_limited:
            raise ParamError(f"the sensing model cannot be turned off with fov {params.fov:g} and sensing_range "
                             f"{params.sensing_range:g}")
        self.sensing = params.sensing_limited if sensing is None else bool(sensing)
        # the paper's sensor without noise, few drones: measurements and Gramian step in plain Python (below)
        self._lists = self.n < LISTS_MAX_N and self._noise is None and not self.sensing
        if self._lists:
            self._Wl = self._W.reshape(-1, 9).tolist()
        self.camera = SE.Camera(params.fov, params.sensing_range)
        self.psi = SE.initial_headings(params.initial_heading, self.p_hat0, self.edges)
        self.w_ij = np.ones(graph.m)   # weights of the current step's measurements (edge k: i -> j, j -> i)
        self.w_ji = np.ones(graph.m)
        self.fleet = None
        if params.vehicle == "rotorpy":
            from bearing_as_agent.core.rotorpy_vehicle import RotorPyFleet
            self.fleet = RotorPyFleet(self.p0, self.psi)
            self.vehicle = None
        else:
            self.vehicle = make_vehicle(params.vehicle, params.vehicle_tau, params.a_max)
        self._pairs = MET.pair_index(self.n)
        self._pairs_list = list(zip(self._pairs[0].tolist(), self._pairs[1].tolist()))
        self._yaw_rate_zero = True
        self.min_distance = np.inf
        self.below_ds_steps = 0
        self.accel_peak, self.accel_sum = 0.0, 0.0   # flown acceleration |v(t + dt) - v(t)| / dt, max and sum
        self.speed_peak = 0.0                        # flown speed max_i |v_i(t)| over the run
        self._track_separation()

    # ------------------------------------------------------------------------------------ measurements
    def _measure(self):
        """Measured edge bearings (an (M, 3) array, or M lists of 3 on the plain-Python path) and every drone's
        measurement lists at the current step (computed once per step for all drones, as plain lists: this runs
        every step of every distributed run)."""
        if self._cache_step != self.steps_done:
            if self._lists:
                bl, prox = bearings_proximity_lists(self.p, self._edges_list, self.params.r_prox)
                self._beta_m = bl
            else:
                beta_true, d = B.bearings(self.p, self.edges)
                beta = beta_true if self._noise is None else self._noise.apply(beta_true[None], self.steps_done)[0]
                self._beta_m = beta
                if self.sensing:   # what the cameras see: the true geometry and headings of step t
                    self.w_ij, self.w_ji = SE.directed_weights(beta_true, d, self.psi, self.edges, self.camera)
                prox = proximity(self.p, self.params.r_prox)
                bl = beta.tolist()
            self._v_l = self.v.tolist()
            self._psi_l = self.psi.tolist()
            self._per_drone = []
            wl = (self.w_ij.tolist(), self.w_ji.tolist()) if self.sensing else None
            for i in range(self.n):
                k, sign = self._nbr_edges_list[i]
                b_i = [bl[q] if s > 0 else [-bl[q][0], -bl[q][1], -bl[q][2]] for q, s in zip(k, sign)]
                ids, rel_i = prox[i]
                if wl is None:
                    seen, w_i = self._nbr_ids[i], None
                else:   # only the measurements with w_ij > 0 are delivered (s > 0: drone i is the edge's first end)
                    w_all = [wl[0][q] if s > 0 else wl[1][q] for q, s in zip(k, sign)]
                    keep = [a for a, w in enumerate(w_all) if w > 0.0]
                    seen = tuple(self._nbr_ids[i][a] for a in keep)
                    b_i = [b_i[a] for a in keep]
                    w_i = [w_all[a] for a in keep]
                self._per_drone.append((b_i, ids, rel_i, seen, w_i))
            self._cache_step = self.steps_done
        return self._beta_m

    def measurements(self, i: int, arrays: bool = True) -> Measurements:
        """Drone i's Measurements at the current step. arrays=False: the bearings, relative positions and
        velocity as the lists of measurement_lists (the same numbers; the Agent takes them as they are, without
        a round trip through arrays: the in-process network's form). They are the World's own lists of this
        step: read them, do not modify them."""
        seen, b_i, ids, rel_i, rel_v, w_i, heading = self.measurement_lists(i)
        if not arrays:   # positional, in the order of the fields (keyword arguments cost a third of the call)
            return Measurements(int(i), self.steps_done, seen, b_i, self._v_l[i], ids, rel_i, rel_v,
                                None if w_i is None else np.array(w_i), heading)
        return Measurements(drone=int(i), step=self.steps_done, neighbor_ids=seen,
                            bearings=_rows(b_i), applied_velocity=self.v[i].copy(),
                            prox_ids=ids, prox_rel=_rows(rel_i), prox_rel_v=rel_v,
                            weights=None if w_i is None else np.array(w_i), heading=heading)

    def measurement_lists(self, i: int) -> tuple:
        """Drone i's measurements in the lists they are kept in (what the simulator node serializes, without
        building the arrays; measurements(i) makes its arrays from them): (neighbour ids, bearings (K
        lists of 3), proximity ids, relative positions (P lists of 3), relative velocities (P, 3) or None,
        weights or None (1 each), heading). The same numbers (tests/unit/test_sim_ros_measurement_bytes.py)."""
        self._measure()
        b_i, ids, rel_i, seen, w_i = self._per_drone[i]
        rel_v = None if self.vehicle_is_integrator else self.v[list(ids)] - self.v[i]
        return seen, b_i, ids, rel_i, rel_v, w_i, self._psi_l[i]

    # ------------------------------------------------------------------------------------------- step
    def step(self, commands, omega=None) -> None:
        """Apply the velocities (N, 3) and heading rates omega (N,) (None: 0) for one dt: p += dt u,
        psi <- wrap(psi + dt omega), W += dt (-rho W + B) with B = Pi_measured, or the weighted blocks of the
        sensing model."""
        u = np.asarray(commands, dtype=float).reshape(self.n, 3)
        lists = self.n < LISTS_MAX_N
        ul = u.tolist() if lists else None
        # a finite sum proves every number finite; only if it is not, each one (finite numbers may overflow it)
        if not ((lists and math.isfinite(sum(map(sum, ul)))) or np.isfinite(u).all()):
            raise ValueError(f"non-finite velocity command at step {self.steps_done}")
        if omega is not None:
            omega = np.asarray(omega, dtype=float).reshape(self.n)
            if not np.isfinite(omega).all():
                raise ValueError(f"non-finite heading rate at step {self.steps_done}")
        beta = self._measure()
        dt = self.params.dt
        if self._Wl is not None:
            self._Wl = gramian_step_lists(self._Wl, beta, self.params.rho, dt)
            self._W = None
        else:
            blocks = SE.weighted_blocks(beta, self.w_ij, self.w_ji) if self.sensing else B.projectors(beta)
            self._W = self._W + dt * GR.blocks_rate(self._W, blocks, self.params.rho)
        psi_before = self.psi
        if omega is not None:
            self.psi = SE.heading_step(self.psi, omega, dt)
        v_before = self.v
        self._fly(u, omega, dt)
        if self.psi is not psi_before:       # else the heading held: wrap(psi - psi) / dt is 0 for every drone
            self.yaw_rate = SE.wrap_angle(self.psi - psi_before) / dt
            self._yaw_rate_zero = False
        elif not self._yaw_rate_zero:
            self.yaw_rate = np.zeros(self.n)
            self._yaw_rate_zero = True
        if lists:   # v(t) as _measure listed it; the integrator flew v(t + dt) = u
            v_after = ul if self.fleet is None and self.vehicle_is_integrator else self.v.tolist()
            a_peak, a_sum, s_peak = motion_lists(v_after, self._v_l, dt)
        else:
            a_peak, a_sum, s_peak = motion_numpy(self.v, v_before, dt)
        self.accel_peak = max(self.accel_peak, a_peak)
        self.accel_sum += a_sum / self.n     # accel.mean(), the same division without its overhead
        self.speed_peak = max(self.speed_peak, s_peak)
        self.steps_done += 1
        self._track_separation()

    def _fly(self, u, omega, dt) -> None:
        """The vehicle's step under the command (u, omega) held for dt: p, v (and psi with RotorPy)."""
        if self.fleet is not None:
            self.p, self.v = self.fleet.step(u, omega, dt)
            if omega is not None:
                self.psi = self.fleet.psi           # the heading the quadrotor flew
        elif self.vehicle_is_integrator:
            self.p = self.p + dt * u                # explicit Euler, bit for bit the centralized step
            self.v = u.copy()
        else:
            self.p, self.v = self.vehicle.step(self.p, self.v, u, dt)

    @property
    def W(self) -> np.ndarray:
        """The exact Gramian's edge blocks (M, 3, 3) (made from the lists on the plain-Python path)."""
        if self._W is None:
            self._W = np.array(self._Wl).reshape(-1, 3, 3)
        return self._W

    @property
    def vehicle_is_integrator(self) -> bool:
        return self.params.vehicle == "integrator"

    def accel_mean(self) -> float:
        """Mean over the steps so far and the drones of the flown acceleration."""
        return self.accel_sum / max(self.steps_done, 1)

    def odometry(self, i: int) -> tuple:
        """Drone i's odometry at the current step: (position p_i (3,), velocity v_i (3,), heading psi_i, heading
        rate flown over the last step), in the world frame (what /drone_<i>/odom carries)."""
        return self.p[i].copy(), self.v[i].copy(), float(self.psi[i]), float(self.yaw_rate[i])

    def _track_separation(self) -> None:
        if self.n < LISTS_MAX_N:
            dmin = min_pair_distance_lists(self.p.tolist(), self._pairs_list)
        else:
            dmin = float(MET.min_pair_distance(self.p, self._pairs))
        self.min_distance = min(self.min_distance, dmin)
        self.below_ds_steps += dmin < self.params.d_safe
        self._dmin_now = dmin

    @property
    def t(self) -> float:
        return self.steps_done * self.params.dt

    # ---------------------------------------------------------------------------------------- metrics
    def spectrum(self):
        """(eigenvalues ascending, eigenvectors (3N, 3N-3)) of the exact Gramian off the translations."""
        if self._spectrum_step != self.steps_done:
            self._spectrum = GR.spectrum(GR.assemble(self.W, self.edges, self.n), self.n)
            self._spectrum_step = self.steps_done
        return self._spectrum

    def metrics(self, p_hat=None) -> dict:
        """lambda4, lambda5 (exact), estimation error of `p_hat` (N, 3) (nan if None), formation error, the
        smallest pairwise distance at this step (min_pair_distance),
        tied = lambda5 within tie_tol of lambda4, sensing_edges (edges seen in either direction at this step) and
        sensing_rigid (that framework infinitesimally bearing rigid: rank test, core.sensing.sensing_rigidity)."""
        w, _ = self.spectrum()
        est = float("nan") if p_hat is None else float(MET.estimation_error(np.asarray(p_hat, float), self.p))
        return {"lambda4": float(w[0]), "lambda5": float(w[1]), "estimation_error": est,
                "formation_error": float(MET.formation_error(self.p, self.p_des)),
                "formation_error_yawfree": float(MET.formation_error_yawfree(self.p, self.p_des)),
                "tied": bool(GR.tie_mask(w, self.params.tie_tol).sum() > 1), "min_pair_distance": self._dmin_now,
                **self.sensing_framework()}

    def sensing_framework(self) -> dict:
        """{"sensing_edges": edges seen in either direction at this step, "sensing_rigid": that framework IBR at
        p(t)}; without the sensing model every edge is seen (rank of the whole graph at p(t))."""
        self._measure()
        rigid, count = SE.sensing_rigidity(self.p, self.edges, self.w_ij, self.w_ji)
        return {"sensing_edges": int(count), "sensing_rigid": bool(rigid)}


def _rows(x: list) -> np.ndarray:
    """np.array(x).reshape(-1, 3) of a list of [x, y, z] lists (a non-empty one is (K, 3) already)."""
    return np.array(x) if x else np.empty((0, 3))


# ------------------------------------------------------------------------------ per-step motion figures
# Below this many drones the flown acceleration, peak speed and smallest pair distance of a step are taken in
# plain Python over lists: at N = 7 the fixed cost of the numpy forms' twenty small calls, not the arithmetic,
# is what a step pays. The same operations in the same order give the same numbers bit for bit: a squared norm
# summed x, y, z (core.metrics.squared_norm), the square root after the min or max (monotonic), and the sum
# over the drones in order from 0, which is numpy's for fewer than 8 numbers (it sums 8 or more pairwise; the
# builtin sum() compensates, so it is not used). Finite inputs only: step() refuses non-finite commands, and
# a non-finite figure falls back to the numpy forms (their NaN rule).
LISTS_MAX_N = 8


def motion_numpy(v_after: np.ndarray, v_before: np.ndarray, dt: float) -> tuple[float, float, float]:
    """(max_i, sum_i of the flown acceleration |v_i(t + dt) - v_i(t)| / dt, max_i |v_i(t + dt)|), the plain
    numpy forms (core.metrics)."""
    accel = MET.flown_acceleration(v_after, v_before, dt)
    return float(accel.max()), float(accel.sum()), float(MET.peak_speed(v_after))


def motion_lists(v_after: list, v_before: list, dt: float) -> tuple[float, float, float]:
    """motion_numpy over lists of [x, y, z] (fewer than 8 drones: numpy's sum is then sequential)."""
    a_peak, a_sum, s2 = -math.inf, 0.0, -math.inf
    for (x, y, z), (x0, y0, z0) in zip(v_after, v_before):
        dx, dy, dz = x - x0, y - y0, z - z0
        a = math.sqrt(dx * dx + dy * dy + dz * dz) / dt
        if a > a_peak:
            a_peak = a
        a_sum += a
        q = x * x + y * y + z * z
        if q > s2:
            s2 = q
    s_peak = math.sqrt(s2)
    if not (math.isfinite(a_sum) and math.isfinite(s_peak)):
        return motion_numpy(np.array(v_after), np.array(v_before), dt)
    return a_peak, a_sum, s_peak


def min_pair_distance_lists(p: list, pairs: list) -> float:
    """core.metrics.min_pair_distance of positions p (lists of [x, y, z]) over pairs [(i, j)], i < j."""
    m = math.inf
    for i, j in pairs:
        a, b = p[j], p[i]
        dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
        q = dx * dx + dy * dy + dz * dz
        if q < m:
            m = q
    if not math.isfinite(m):
        return float(MET.min_pair_distance(np.array(p), MET.pair_index(len(p))))
    return math.sqrt(m)


def bearings_proximity_lists(p: np.ndarray, edges: list, r_prox: float) -> tuple[list, list]:
    """(core.bearings.bearings(p, edges)[0].tolist(), proximity_all_pairs(p, r_prox)) in plain floats: the same
    differences, einsum's sum of their squares ((x^2 + z^2) + y^2, core.bearings.einsum3_order_holds; else
    numpy's einsum itself), IEEE's square root and division, so every number is that of the numpy forms.
    Each pair is tested once; the far end's p_i - p_j is subtracted, not negated (the sign of an exact 0)."""
    if not B.einsum3_order_holds():
        return _bearings_proximity_einsum(p, edges, r_prox)
    pl = p.tolist()
    beta = []
    for i, j in edges:
        (xi, yi, zi), (xj, yj, zj) = pl[i], pl[j]
        x, y, z = xj - xi, yj - yi, zj - zi
        d = math.sqrt((x * x + z * z) + y * y)
        beta.append([x / d, y / d, z / d])
    r2 = r_prox ** 2
    n = len(pl)
    ids = [[] for _ in range(n)]
    rels = [[] for _ in range(n)]
    for i in range(n - 1):
        xi, yi, zi = pl[i]
        ids_i, rels_i = ids[i], rels[i]
        for j in range(i + 1, n):
            xj, yj, zj = pl[j]
            x, y, z = xj - xi, yj - yi, zj - zi
            if (x * x + z * z) + y * y < r2:
                ids_i.append(j)
                rels_i.append([x, y, z])
                ids[j].append(i)
                rels[j].append([xi - xj, yi - yj, zi - zj])
    return beta, [(tuple(a), b) for a, b in zip(ids, rels)]


def _bearings_proximity_einsum(p: np.ndarray, edges: list, r_prox: float) -> tuple[list, list]:
    """bearings_proximity_lists with numpy's einsum for the squared lengths (one all-pairs difference: the
    edge (i, j) is the pair's p_j - p_i, its length the square root of the pair's d2)."""
    rel = p[None, :, :] - p[:, None, :]            # rel[i, j] = p_j - p_i
    d2 = np.einsum("ijx,ijx->ij", rel, rel).tolist()
    rl = rel.tolist()
    beta = []
    for i, j in edges:
        x, y, z = rl[i][j]
        d = math.sqrt(d2[i][j])
        beta.append([x / d, y / d, z / d])
    r2 = r_prox ** 2
    out = []
    for i, (row, d2i) in enumerate(zip(rl, d2)):
        ids = [j for j, q in enumerate(d2i) if q < r2 and j != i]
        out.append((tuple(ids), [row[j] for j in ids]))
    return beta, out


def gramian_step_lists(W: list, beta: list, rho: float, dt: float) -> list:
    """W + dt * core.gramian.blocks_rate(W, core.bearings.projectors(beta), rho) over lists: W M lists of 9
    floats (row-major 3 x 3 blocks), beta M lists of 3; per entry w + dt (-rho w + (I3 - b b^T)), numpy's
    operations in its order. The lower triangle is the upper one: W(0) = g0 I3 and every increment is
    symmetric bit for bit (b_x b_y = b_y b_x), so W stays exactly symmetric."""
    nr = -rho
    out = []
    for w, (bx, by, bz) in zip(W, beta):
        xy = w[1] + dt * (nr * w[1] + (0.0 - bx * by))
        xz = w[2] + dt * (nr * w[2] + (0.0 - bx * bz))
        yz = w[5] + dt * (nr * w[5] + (0.0 - by * bz))
        out.append([w[0] + dt * (nr * w[0] + (1.0 - bx * bx)), xy, xz,
                    xy, w[4] + dt * (nr * w[4] + (1.0 - by * by)), yz,
                    xz, yz, w[8] + dt * (nr * w[8] + (1.0 - bz * bz))])
    return out


# ------------------------------------------------------------------------------------------ proximity
# below this many drones the all-pairs test is cheaper than building a k-d tree (measured: 4x at N = 7)
_KDTREE_MIN_N = 32


def proximity(p: np.ndarray, r_prox: float) -> list:
    """For each drone i: (ids of the drones j != i with |p_j - p_i|^2 < r_prox^2, ascending; their p_j - p_i
    as lists). All pairs for a few drones, else a k-d tree (`proximity_kdtree`): the same answer, number for
    number."""
    return proximity_all_pairs(p, r_prox) if len(p) < _KDTREE_MIN_N else proximity_kdtree(p, r_prox)


def proximity_kdtree(p: np.ndarray, r_prox: float) -> list:
    """`proximity` by a k-d tree: it proposes the pairs within r_prox (with a margin), and the test on
    p_j - p_i is that of `proximity_all_pairs`, so the answer is the same, number for number."""
    from scipy.spatial import cKDTree

    n = len(p)
    out = [((), []) for _ in range(n)]
    if n < 2:
        return out
    pairs = cKDTree(p).query_pairs(r_prox * (1.0 + 1e-9), output_type="ndarray")
    if len(pairs) == 0:
        return out
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    rel = p[b] - p[a]                                                    # p_j - p_i for the pair (i, j)
    keep = np.einsum("kx,kx->k", rel, rel) < r_prox ** 2
    a, b, rel = a[keep], b[keep], rel[keep]
    order = np.lexsort((b, a))                                           # by drone, then neighbour id
    return _per_drone(n, a[order], b[order], rel[order])


def proximity_all_pairs(p: np.ndarray, r_prox: float) -> list:
    """The plain all-pairs form of `proximity` (O(N^2))."""
    rel = p[None, :, :] - p[:, None, :]            # rel[i, j] = p_j - p_i
    d2 = np.einsum("ijx,ijx->ij", rel, rel)
    near = d2 < r_prox ** 2
    near &= _off_diagonal(len(p))                  # no drone is its own neighbour
    a, b = np.nonzero(near)                        # by drone, then neighbour id
    return _per_drone(len(p), a, b, rel[a, b])


@functools.lru_cache(maxsize=8)
def _off_diagonal(n: int) -> np.ndarray:
    return ~np.eye(n, dtype=bool)


def _per_drone(n: int, a: np.ndarray, b: np.ndarray, rel: np.ndarray) -> list:
    """Pairs (a, b) sorted by a then b, rel[k] = p_b - p_a  ->  per drone (ids tuple, list of rel lists)."""
    out = [((), []) for _ in range(n)]
    starts = np.searchsorted(a, np.arange(n + 1)).tolist()
    bl, rl = b.tolist(), rel.tolist()
    for i in range(n):
        s, e = starts[i], starts[i + 1]
        if e > s:
            out[i] = (tuple(bl[s:e]), rl[s:e])
    return out
