"""The physical world of the distributed backends: true positions, what each drone's sensors measure, and the
exact metrics (docs/DESIGN.md, "World contract"). The in-process network (engines/distributed.py) and the ROS
simulator node (ros/sim_node.py) both drive this class, so lockstep over DDS reproduces the in-process run.

Conventions are those of the centralized simulator (centralized.py), step for step:
- measurements at step t are taken at p(t): bearings beta_ij to the graph neighbours (sorted by id; with
  `bearing_noise` > 0 the same noisy edge bearings as the centralized run of that seed, beta_ji = -beta_ij),
  the relative positions p_j - p_i of every drone closer than r_prox, and the velocity applied in step t-1;
- `step(u)` integrates p += dt u (explicit Euler) and the exact Gramian W += dt (-rho W + Pi(measured, t));
- `metrics(p_hat)`: lambda4, lambda5 of that Gramian (exact eigh off the translations), the estimation error
  for the agents' estimates and the formation error. The eigh of the 3N x 3N Gramian is O(N^3) (docs/performance.md, "Scaling with N":
  about 24 ms at N = 112), so callers take metrics only at recorded steps; `spectrum()` caches it per step.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import metrics as MET
from bearing_as_agent.core.formation import check_formation_task
from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import desired_formation, initial_conditions
from bearing_as_agent.distributed.messages import Measurements

from bearing_as_sim.engines.noise import BearingNoise


class World:
    """World(graph, params, seed): run `seed`'s initial conditions (core.scenario), advanced by `step`."""

    def __init__(self, graph: Graph, params: Params, seed: int, p_des=None):
        params.validate()
        if graph.n != params.n:
            raise ParamError(f"graph '{graph.name}' has {graph.n} drones but params.n = {params.n}")
        self.graph, self.params, self.seed = graph, params, int(seed)
        self.n = graph.n
        self.p0, self.p_hat0 = initial_conditions(self.seed, params)
        self.p = self.p0.copy()
        self.p_des = desired_formation(params) if p_des is None else np.asarray(p_des)
        check_formation_task(params.formation_task, self.p_des)
        self.edges = graph.edges
        self.W = GR.initial_blocks(graph.m, params.g0)
        self.u_applied = np.zeros((self.n, 3))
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

    # ------------------------------------------------------------------------------------ measurements
    def _measure(self):
        """Measured edge bearings and every drone's measurement lists at the current step (computed once per
        step for all drones, as plain lists: this runs every step of every distributed run)."""
        if self._cache_step != self.steps_done:
            beta, _ = B.bearings(self.p, self.edges)
            if self._noise is not None:
                beta = self._noise.apply(beta[None], self.steps_done)[0]
            self._beta_m = beta
            prox = proximity(self.p, self.params.r_prox)
            bl = beta.tolist()
            self._per_drone = []
            for i in range(self.n):
                k, sign = self._nbr_edges_list[i]
                b_i = [bl[q] if s > 0 else [-bl[q][0], -bl[q][1], -bl[q][2]] for q, s in zip(k, sign)]
                ids, rel_i = prox[i]
                self._per_drone.append((b_i, ids, rel_i))
            self._cache_step = self.steps_done
        return self._beta_m

    def measurements(self, i: int) -> Measurements:
        self._measure()
        b_i, ids, rel_i = self._per_drone[i]
        return Measurements(drone=int(i), step=self.steps_done, neighbor_ids=self._nbr_ids[i],
                            bearings=np.array(b_i), applied_velocity=self.u_applied[i].copy(),
                            prox_ids=ids, prox_rel=np.array(rel_i).reshape(-1, 3))

    # ------------------------------------------------------------------------------------------- step
    def step(self, commands) -> None:
        """Apply the velocities (N, 3) for one dt: p += dt u, W += dt (-rho W + Pi_measured)."""
        u = np.asarray(commands, dtype=float).reshape(self.n, 3)
        if not np.all(np.isfinite(u)):
            raise ValueError(f"non-finite velocity command at step {self.steps_done}")
        beta = self._measure()
        dt = self.params.dt
        self.W = self.W + dt * GR.blocks_rate(self.W, B.projectors(beta), self.params.rho)
        self.p = self.p + dt * u
        self.u_applied = u.copy()
        self.steps_done += 1

    @property
    def t(self) -> float:
        return self.steps_done * self.params.dt

    # ---------------------------------------------------------------------------------------- metrics
    def spectrum(self):
        """(eigenvalues ascending, eigenvectors (3N, 3N-3)) of the exact Gramian off the translations, computed
        once per step (metrics and the in-process backend's alignments share it)."""
        if self._spectrum_step != self.steps_done:
            self._spectrum = GR.spectrum(GR.assemble(self.W, self.edges, self.n), self.n)
            self._spectrum_step = self.steps_done
        return self._spectrum

    def metrics(self, p_hat=None) -> dict:
        """lambda4, lambda5 (exact), estimation error of `p_hat` (N, 3) (nan if None), formation error,
        tied = lambda5 within tie_tol of lambda4."""
        w, _ = self.spectrum()
        est = float("nan") if p_hat is None else float(MET.estimation_error(np.asarray(p_hat, float), self.p))
        return {"lambda4": float(w[0]), "lambda5": float(w[1]), "estimation_error": est,
                "formation_error": float(MET.formation_error(self.p, self.p_des)),
                "formation_error_yawfree": float(MET.formation_error_yawfree(self.p, self.p_des)),
                "tied": bool(GR.tie_mask(w, self.params.tie_tol).sum() > 1)}


# ------------------------------------------------------------------------------------------ proximity
def proximity(p: np.ndarray, r_prox: float) -> list:
    """For each drone i: (ids of the drones j != i with |p_j - p_i|^2 < r_prox^2, ascending; their p_j - p_i
    as lists). A k-d tree proposes the pairs within r_prox (with a margin), and the test on p_j - p_i is that of
    `proximity_all_pairs`, so the answer is the same, number for number."""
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
    a, b, rel = a[order], b[order], rel[order]
    starts = np.searchsorted(a, np.arange(n + 1))
    bl, rl = b.tolist(), rel.tolist()
    for i in range(n):
        s, e = starts[i], starts[i + 1]
        if e > s:
            out[i] = (tuple(bl[s:e]), rl[s:e])
    return out


def proximity_all_pairs(p: np.ndarray, r_prox: float) -> list:
    """The plain all-pairs form of `proximity` (O(N^2)): the reference it is tested against."""
    rel = p[None, :, :] - p[:, None, :]            # rel[i, j] = p_j - p_i
    d2 = np.einsum("ijx,ijx->ij", rel, rel)
    near = d2 < r_prox ** 2
    np.fill_diagonal(near, False)
    rl, nl = rel.tolist(), near.tolist()
    out = []
    for i in range(len(p)):
        ids = [j for j in range(len(p)) if nl[i][j]]
        out.append((tuple(ids), [rl[i][j] for j in ids]))
    return out
