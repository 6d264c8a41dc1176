"""Sensing model: limited field of view and range, and what they change in (8), (9) and (13)-(19).

Drone i has a heading psi_i (yaw about z, psi_i' = omega_i) and a camera with axis a(psi) = (cos psi, sin psi, 0),
full field of view F [deg] and range R_s [m]. The directed measurement i -> j has the smooth weight

    w_ij = sigma_r(d_ij) sigma_f(a(psi_i) . beta_ij)

with C1 cosine ramps (docs/method.md, "Sensing constraints"). The edge {i, j} carries
1/2 (w_ij Pi(beta_ij) + w_ji Pi(beta_ji)) in L_beta, the observer (8) and the Gramian (9); without noise that is
W_k Pi_k with the edge weight W_k = 1/2 (w_ij + w_ji), so the engines can pass W_k as today's `edge_weight`.

With F = 360 and R_s = 0 every weight is exactly 1 and every derivative exactly 0: the blocks are today's Pi_k
bit for bit and the gradient is today's core.active_sensing gradient.

Arrays: edges (M, 2) as everywhere (edge k = (i, j), i < j, beta_k = beta_ij, beta_ji = -beta_k); leading axes
are runs. Each batched function has a per-drone form ending in `_i` that takes drone i's own measurements and
its neighbours' headings (it treats drone i and its neighbours as a star and calls the batched rule, so the
rule is written once).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import active_sensing, graphs
from .bearings import bearings, edge_vectors, incidence, projectors
from .params import ParamError, camera_limited, check_field, parse_initial_heading

# Width of the FoV ramp [deg]: sigma_f rises from 0 at F/2 off the axis to 1 at F/2 - delta.
FOV_RAMP_DEG = 10.0
# The range ramp falls from 1 at RANGE_RAMP_START * R_s to 0 at R_s.
RANGE_RAMP_START = 0.8


@dataclass(frozen=True, eq=False)
class Camera:
    """The camera every drone carries: full field of view `fov` [deg] (360 = omnidirectional), range
    `sensing_range` [m] (0 = unlimited) and FoV ramp width `delta` [deg].

    A scalar camera is valid by construction (core.params.check_field: 0 < fov <= 360, sensing_range >= 0,
    finite). In a batch of runs with different cameras (`Camera.per_run`) `fov` and `sensing_range` are (R, 1)
    arrays, one checked camera per run, which broadcast against the (R, M) measurements; each run then gets bit
    for bit what its own scalar camera gives (the same floats: the band of each distinct F comes from the
    scalar `fov_band`)."""
    fov: float | np.ndarray = 360.0
    sensing_range: float | np.ndarray = 0.0
    delta: float = FOV_RAMP_DEG

    def __post_init__(self) -> None:
        if np.ndim(self.fov) == 0:
            check_field("fov", self.fov)
            check_field("sensing_range", self.sensing_range)

    @classmethod
    def per_run(cls, cameras: Sequence["Camera"]) -> "Camera":
        """One camera per run from the runs' own scalar cameras (already checked; they share one ramp width)."""
        deltas = {c.delta for c in cameras}
        if len(deltas) != 1 or any(np.ndim(c.fov) != 0 for c in cameras):
            raise ParamError("Camera.per_run needs one scalar camera per run, all with one ramp width")
        fovs = np.array([c.fov for c in cameras], dtype=float)
        ranges = np.array([c.sensing_range for c in cameras], dtype=float)
        return cls(fovs[:, None], ranges[:, None], deltas.pop())

    @property
    def limited(self) -> bool:
        """Whether this scalar camera cuts any bearing (Params.sensing_limited's rule)."""
        return camera_limited(self.fov, self.sensing_range)

    def rows(self, rows) -> "Camera":
        """The cameras of a subset of the runs (a per-run camera; a scalar one is everyone's)."""
        if np.ndim(self.fov) == 0:
            return self
        return Camera(self.fov[rows], self.sensing_range[rows], self.delta)

    def __eq__(self, other) -> bool:
        return (isinstance(other, Camera) and self.delta == other.delta
                and np.array_equal(self.fov, other.fov) and np.array_equal(self.sensing_range, other.sensing_range))

    __hash__ = None


# --- activations -------------------------------------------------------------------------------------------

def ramp(x: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(S, dS/dx) of the C1 cosine ramp S(x; lo, hi) = 1/2 (1 - cos(pi (x - lo)/(hi - lo))) on [lo, hi], 0 below,
    1 above; lo < hi (floats, or arrays that broadcast against x). dS vanishes at both ends, so S is C1 (not C2)."""
    x = np.asarray(x, dtype=float)
    width = hi - lo
    t = np.clip((x - lo) / width, 0.0, 1.0)
    s = 0.5 * (1.0 - np.cos(np.pi * t))
    inside = (x > lo) & (x < hi)
    ds = np.where(inside, 0.5 * np.pi / width * np.sin(np.pi * t), 0.0)
    return s, ds


def range_activation(d: np.ndarray, sensing_range) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_r, sigma_r') with sigma_r(d) = 1 - S(d; 0.8 R_s, R_s); R_s = 0 means sigma_r == 1. sensing_range: a
    float, or an array that broadcasts against d (one range per run, Camera.per_run)."""
    d = np.asarray(d, dtype=float)
    if np.ndim(sensing_range) == 0:
        if sensing_range <= 0.0:
            return np.ones_like(d), np.zeros_like(d)
        s, ds = ramp(d, RANGE_RAMP_START * sensing_range, sensing_range)
        return 1.0 - s, -ds
    limited = np.asarray(sensing_range) > 0.0
    rs = np.where(limited, sensing_range, 1.0)   # any band for the unlimited runs: their values are replaced
    s, ds = ramp(d, RANGE_RAMP_START * rs, rs)
    return np.where(limited, 1.0 - s, 1.0), np.where(limited, -ds, 0.0)


def fov_band(fov: float, delta: float = FOV_RAMP_DEG) -> tuple[float, float] | None:
    """(lo, hi) of the FoV ramp in c = a . beta: lo = cos(F/2), hi = cos(max(F/2 - delta, 0)); None for F >= 360.

    The clamp keeps hi <= 1 for narrow cameras (F <= 2 delta): there the ramp spans the whole half-angle and only
    the axis itself has weight 1. Without it F/2 - delta < 0 would give hi = cos|F/2 - delta| <= lo."""
    if fov >= 360.0:
        return None
    half = math.radians(fov / 2.0)
    return math.cos(half), math.cos(max(half - math.radians(delta), 0.0))


def fov_activation(c: np.ndarray, fov, delta: float = FOV_RAMP_DEG) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_f, sigma_f') with sigma_f(c) = S(c; cos(F/2), cos(F/2 - delta)); F = 360 means sigma_f == 1 (a ramp
    ending at cos 180 deg = -1 would still cut the bearings straight behind). fov: a float, or an array that
    broadcasts against c (one field of view per run, Camera.per_run)."""
    c = np.asarray(c, dtype=float)
    if np.ndim(fov) == 0:
        band = fov_band(fov, delta)
        if band is None:
            return np.ones_like(c), np.zeros_like(c)
        return ramp(c, *band)
    lo, hi, omni = fov_bands(fov, delta)
    s, ds = ramp(c, lo, hi)
    return np.where(omni, 1.0, s), np.where(omni, 0.0, ds)


def fov_bands(fov, delta: float = FOV_RAMP_DEG) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fov_band of every entry of the array fov: (lo, hi, omni) arrays of fov's shape, the floats of the scalar
    rule; omnidirectional entries (omni True) get the placeholder band (-2, -1), whose values are not used."""
    values, index = np.unique(fov, return_inverse=True)
    bands = np.array([fov_band(float(f), delta) or (-2.0, -1.0) for f in values])
    lo, hi = (bands[:, col][index].reshape(np.shape(fov)) for col in (0, 1))
    return lo, hi, np.asarray(fov) >= 360.0


def camera_axis(psi: np.ndarray) -> np.ndarray:
    """a(psi) = (cos psi, sin psi, 0): (..., 3) from (...)."""
    psi = np.asarray(psi, dtype=float)
    return np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)


def camera_axis_perp(psi: np.ndarray) -> np.ndarray:
    """a^perp(psi) = da/dpsi = (-sin psi, cos psi, 0)."""
    psi = np.asarray(psi, dtype=float)
    return np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=-1)


# --- weights -----------------------------------------------------------------------------------------------

def measurement_weight_grad(b: np.ndarray, d: np.ndarray, psi: np.ndarray, camera: Camera):
    """The weight of the measurements o -> t made by observers with headings psi (...), bearings b = beta_ot
    (..., 3) and distances d (...), and its derivatives. Returns (w, q, r):

        w = sigma_r(d) sigma_f(c),  c = a(psi) . b
        q = dw/dp_o = -sigma_r'(d) sigma_f(c) b - sigma_r(d) sigma_f'(c) Pi(b) a / d     (dw/dp_t = -q)
        r = dw/dpsi = sigma_r(d) sigma_f'(c) (a^perp . b)
    """
    b = np.asarray(b, dtype=float)
    d = np.asarray(d, dtype=float)
    psi = np.asarray(psi, dtype=float)
    # a = camera_axis(psi) and a^perp = camera_axis_perp(psi) are horizontal: their dot products need only
    # b's x, y and one cos, sin per measurement
    cs, sn = np.cos(psi), np.sin(psi)
    bx, by = b[..., 0], b[..., 1]
    c = cs * bx + sn * by                                                 # a . b
    sr, dsr = range_activation(d, camera.sensing_range)
    sf, dsf = fov_activation(c, camera.fov, camera.delta)
    a = np.stack([cs, sn, np.zeros_like(cs)], axis=-1)
    pi_a = a - b * c[..., None]                                           # Pi(b) a without forming Pi
    q = -(dsr * sf)[..., None] * b - (sr * dsf / d)[..., None] * pi_a
    r = sr * dsf * (cs * by - sn * bx)                                    # a^perp . b
    return sr * sf, q, r


def measurement_weight(b: np.ndarray, d: np.ndarray, psi: np.ndarray, camera: Camera) -> np.ndarray:
    """w = sigma_r(d) sigma_f(a(psi) . b) for measurements with bearings b (..., 3), distances d, headings psi."""
    b = np.asarray(b, dtype=float)
    psi = np.asarray(psi, dtype=float)
    sr, _ = range_activation(d, camera.sensing_range)
    sf, _ = fov_activation(np.cos(psi) * b[..., 0] + np.sin(psi) * b[..., 1], camera.fov, camera.delta)
    return sr * sf


def directed_weights(beta: np.ndarray, d: np.ndarray, psi: np.ndarray, edges: np.ndarray, camera: Camera):
    """(w_ij, w_ji) (..., M) for every edge k = (i, j): beta (..., M, 3) = beta_ij, d (..., M), headings psi
    (..., N). w_ij is drone i's measurement of j, w_ji drone j's of i (bearing -beta_k)."""
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    psi = np.asarray(psi, dtype=float)
    return (measurement_weight(beta, d, psi[..., edges[:, 0]], camera),
            measurement_weight(-np.asarray(beta), d, psi[..., edges[:, 1]], camera))


def directed_weights_i(beta_nbrs: np.ndarray, d_nbrs: np.ndarray, psi_i, psi_nbrs: np.ndarray, camera: Camera):
    """Per-drone form: (w_ij, w_ji) (..., K) from drone i's bearings beta_ij (..., K, 3), distances (..., K), its
    heading psi_i (...) and its neighbours' headings (..., K)."""
    psi_i = np.asarray(psi_i, dtype=float)[..., None]
    return (measurement_weight(beta_nbrs, d_nbrs, psi_i, camera),
            measurement_weight(-np.asarray(beta_nbrs), d_nbrs, psi_nbrs, camera))


def directed_weight_grads(beta: np.ndarray, d: np.ndarray, psi: np.ndarray, edges: np.ndarray, camera: Camera):
    """measurement_weight_grad of both directions of every edge k = (i, j): (w_ij, q_ij, r_ij, w_ji, q_ji, r_ji),
    from beta (..., M, 3) = beta_ij, d (..., M) and the headings psi (..., N). The engines' compiled form
    (bearing_as_sim.engines.kernels.sensing) has the same contract."""
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    psi = np.asarray(psi, dtype=float)
    return (*measurement_weight_grad(beta, d, psi[..., edges[:, 0]], camera),
            *measurement_weight_grad(-np.asarray(beta), d, psi[..., edges[:, 1]], camera))


def edge_weights(w_ij, w_ji):
    """W_k = 1/2 (w_ij + w_ji): each edge's share of information, counted once per edge."""
    return 0.5 * (np.asarray(w_ij) + np.asarray(w_ji))


def weighted_blocks(beta_ij: np.ndarray, w_ij: np.ndarray, w_ji: np.ndarray,
                    beta_ji: np.ndarray | None = None) -> np.ndarray:
    """Edge blocks (..., M, 3, 3) of L_beta, the observer (8) and the Gramian (9):
    1/2 (w_ij Pi(beta_ij) + w_ji Pi(beta_ji)). beta_ji None (no noise, or one noisy bearing per edge):
    Pi(beta_ji) = Pi(beta_ij) and the block is W_k Pi_k. Pass them where Pi_k is passed today
    (gramian.blocks_rate, bearings.laplacian_from_blocks)."""
    P = projectors(np.asarray(beta_ij, dtype=float))
    if beta_ji is None:
        return edge_weights(w_ij, w_ji)[..., None, None] * P
    P2 = projectors(np.asarray(beta_ji, dtype=float))
    return 0.5 * (np.asarray(w_ij)[..., None, None] * P + np.asarray(w_ji)[..., None, None] * P2)


# --- the weighted active-sensing gradient ------------------------------------------------------------------

def information_rate(p: np.ndarray, psi: np.ndarray, V: np.ndarray, edges: np.ndarray, camera: Camera,
                     weights: np.ndarray | None = None) -> np.ndarray:
    """f(p, psi) = sum_k W_k tr(Pi_k S_k): the part of lambda4' = -rho lambda4 + v^T L_w v that moves with the
    positions and headings (G and v held fixed; S_k as in core.active_sensing.edge_moments)."""
    beta, d = bearings(p, edges)
    W = edge_weights(*directed_weights(beta, d, psi, edges, camera))
    Sm = active_sensing.edge_moments(V, weights, edges)
    s = np.trace(Sm, axis1=-2, axis2=-1) - np.einsum("...mx,...mxy,...my->...m", beta, Sm, beta)
    return np.sum(W * s, axis=-1)


def gradient(V: np.ndarray, beta: np.ndarray, d_hat: np.ndarray, psi: np.ndarray, edges: np.ndarray,
             camera: Camera, d_min: float, weights: np.ndarray | None = None,
             edge_mask: np.ndarray | None = None, E: np.ndarray | None = None, weight_grads=directed_weight_grads):
    """(g (..., N, 3), h (..., N), scale (..., N)): d/dp_i and d/dpsi_i of f = sum_k W_k tr(Pi_k S_k) and a bound
    of |g_i| for active_sensing.direction.

    V = v4 (..., N, 3), or a basis of the tied cluster (..., N, 3, K) with weights (..., K) as in
    active_sensing.gradient; beta (..., M, 3) measured bearings; d_hat (..., M) estimated distances, floored at
    d_min (the weights, their derivatives and the 2/d factor all use the floored value); psi (..., N);
    edge_mask (..., M) in {0, 1} drops absent edges; weight_grads: directed_weight_grads or a form with its
    contract (the engines' compiled one). With s_k = tr(Pi_k S_k) and edge k = (i, j):

        g_i = sum_k W_k (2/d) Pi_k S_k beta_k  [active_sensing]  +  s_k dW_k/dp_i,
        dW_k/dp_i = 1/2 (q_ij - q_ji), dW_k/dp_j = -dW_k/dp_i,
        h_i = sum_k s_k 1/2 r_ij,   h_j = sum_k s_k 1/2 r_ji      (measurement_weight_grad's q, r)
        scale_i = today's scale with W_k + sum_k tr S_k |dW_k/dp_i|   (|Pi S beta| <= tr S, s_k <= tr S_k)
    """
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    n = V.shape[-3] if weights is not None else V.shape[-2]
    E = incidence(n, edges) if E is None else E
    psi = np.asarray(psi, dtype=float)
    d = np.maximum(d_hat, d_min)
    w_ij, q_ij, r_ij, w_ji, q_ji, r_ji = weight_grads(beta, d, psi, edges, camera)
    W = edge_weights(w_ij, w_ji)
    dW = 0.5 * (q_ij - q_ji)
    if edge_mask is not None:
        W, dW = W * edge_mask, dW * edge_mask[..., None]
        r_ij, r_ji = r_ij * edge_mask, r_ji * edge_mask
    if weights is None:
        Wd = edge_vectors(V, edges)                                        # (..., M, 3)
        g, scale = active_sensing.gradient_from_moments(Wd[..., :, None] * Wd[..., None, :], beta, d_hat, edges,
                                                        n, d_min, edge_weight=W, E=E)
        trS = np.einsum("...mx,...mx->...m", Wd, Wd)
        s = trS - np.einsum("...mx,...mx->...m", Wd, beta) ** 2
    else:
        Sb, trS, proj = active_sensing.cluster_products(V, weights, beta, edges)   # as gradient_cluster
        g, scale = active_sensing.gradient_from_products(Sb, trS, beta, d_hat, E, d_min, W)
        s = trS - np.einsum("...ma,...a->...m", proj * proj, weights)
    g = g - np.matmul(E, s[..., None] * dW)
    first, second = np.maximum(-E, 0.0), np.maximum(E, 0.0)              # i = edges[k, 0], j = edges[k, 1]
    h = (np.matmul(first, (0.5 * s * r_ij)[..., None]) + np.matmul(second, (0.5 * s * r_ji)[..., None]))[..., 0]
    dWn = np.sqrt(np.einsum("...mx,...mx->...m", dW, dW))
    scale = scale + np.matmul(np.abs(E), (trS * dWn)[..., None])[..., 0]
    return g, h, scale


def gradient_i(v_diff: np.ndarray, beta_nbrs: np.ndarray, d_hat_nbrs: np.ndarray, psi_i, psi_nbrs: np.ndarray,
               camera: Camera, d_min: float, weights: np.ndarray | None = None):
    """One drone's (g_i (..., 3), h_i (...), scale_i (...)) from its own edges: v_diff = v4_i - v4_j (..., K, 3)
    or (..., K, 3, A) with weights (..., A), measured beta_ij (..., K, 3), d_hat_ij (..., K), its heading psi_i
    and its neighbours' headings psi_j (..., K) (dw_ji/dp_i needs them). Drone i and its neighbours as a star
    with edges (0, k): the batched rule, row 0."""
    v_diff = np.asarray(v_diff, dtype=float)
    k = beta_nbrs.shape[-2]
    axis = -3 if weights is not None else -2
    zero = np.zeros_like(np.take(v_diff, [0], axis=axis))
    V = np.concatenate([zero, v_diff], axis=axis)                          # V_k - V_0 = v_diff_k (sign is free)
    psi_i = np.asarray(psi_i, dtype=float)
    psi = np.concatenate([psi_i[..., None], np.broadcast_to(psi_nbrs, psi_i.shape + (k,))], axis=-1)
    star = np.stack([np.zeros(k, dtype=int), np.arange(1, k + 1)], axis=1)
    g, h, scale = gradient(V, beta_nbrs, d_hat_nbrs, psi, star, camera, d_min, weights=weights)
    return g[..., 0, :], h[..., 0], scale[..., 0]


def heading_command(h: np.ndarray, k_psi: float, yaw_rate_max: float) -> np.ndarray:
    """AS yaw rate omega_i = clip(k_psi h_i, +-yaw_rate_max); yaw_rate_max = 0 means no limit."""
    omega = k_psi * np.asarray(h, dtype=float)
    return np.clip(omega, -yaw_rate_max, yaw_rate_max) if yaw_rate_max > 0 else omega


# --- CLF-only yaw law --------------------------------------------------------------------------------------

def wrap_angle(x: np.ndarray) -> np.ndarray:
    """x wrapped into (-pi, pi]."""
    x = np.asarray(x, dtype=float)
    return x - 2.0 * np.pi * np.ceil((x - np.pi) / (2.0 * np.pi))


def heading_step(psi: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Explicit Euler of psi' = omega, wrapped into (-pi, pi]."""
    return wrap_angle(np.asarray(psi) + dt * np.asarray(omega))


def _aim(t: np.ndarray, psi: np.ndarray, k_psi: float, yaw_rate_max: float) -> np.ndarray:
    # Turn toward the horizontal direction of t (..., 3); no turn where t has no horizontal part.
    nxy = np.hypot(t[..., 0], t[..., 1])
    ok = nxy > 1e-9 * np.sqrt(np.einsum("...x,...x->...", t, t))
    err = np.where(ok, wrap_angle(np.arctan2(t[..., 1], t[..., 0]) - psi), 0.0)
    return heading_command(err, k_psi, yaw_rate_max)


def _to_neighbours(p_hat: np.ndarray, edges: np.ndarray, edge_mask=None) -> np.ndarray:
    # sum_{j in N_i} (p_hat_j - p_hat_i): the direction of the neighbours' centroid (its angle is the mean's).
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    z = edge_vectors(p_hat, edges)
    if edge_mask is not None:
        z = z * edge_mask[..., None]
    return -np.matmul(incidence(p_hat.shape[-2], edges), z)


def centroid_yaw_rate(p_hat: np.ndarray, psi: np.ndarray, edges: np.ndarray, k_psi: float, yaw_rate_max: float,
                      edge_mask: np.ndarray | None = None) -> np.ndarray:
    """CLF-only yaw law: omega_i = clip(k_psi wrap(angle of (centroid of the neighbours' estimates - p_hat_i)
    - psi_i), +-yaw_rate_max); (..., N) from p_hat (..., N, 3), psi (..., N)."""
    return _aim(_to_neighbours(p_hat, edges, edge_mask), np.asarray(psi, dtype=float), k_psi, yaw_rate_max)


def centroid_yaw_rate_i(p_hat_i: np.ndarray, p_hat_nbrs: np.ndarray, psi_i, k_psi: float, yaw_rate_max: float):
    """Per-drone centroid law from p_hat_i (..., 3) and the neighbours' estimates (..., K, 3)."""
    t = np.sum(p_hat_nbrs - p_hat_i[..., None, :], axis=-2)
    return _aim(t, np.asarray(psi_i, dtype=float), k_psi, yaw_rate_max)


def initial_headings(spec, p_hat: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """psi(0) (..., N): "centroid" (each camera at its neighbours' estimated centroid, 0 where that is straight
    above or below), "zero", or N headings [rad] (a sequence or a comma-separated string)."""
    p_hat = np.asarray(p_hat, dtype=float)
    n = p_hat.shape[-2]
    spec = parse_initial_heading(spec, n)
    if spec == "zero":
        return np.zeros(p_hat.shape[:-1])
    if spec == "centroid":
        t = _to_neighbours(p_hat, edges)
        return np.arctan2(t[..., 1], t[..., 0])
    return np.broadcast_to(wrap_angle(np.array(spec)), p_hat.shape[:-1]).copy()


# --- sensing framework -------------------------------------------------------------------------------------

def sensing_edges(w_ij: np.ndarray, w_ji: np.ndarray, w_min: float = 0.0) -> np.ndarray:
    """Edges of the sensing framework (..., M) bool: seen in either direction, max(w_ij, w_ji) > w_min."""
    return np.maximum(w_ij, w_ji) > w_min


def sensing_rigidity(p: np.ndarray, edges: np.ndarray, w_ij: np.ndarray, w_ji: np.ndarray, w_min: float = 0.0):
    """(infinitesimally bearing rigid (...), number of sensing edges (...)) of the framework of the edges seen in
    either direction at positions p (..., N, 3): rank L_beta over those edges = 3N - 4 (graphs.bearing_rank).
    The weighted Laplacian sum_k W_k Pi_k has the same rank (a sum of PSD terms with positive weights), and the
    unweighted one does not mistake a small weight for a missing edge."""
    p = np.asarray(p, dtype=float)
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    n = p.shape[-2]
    seen = np.broadcast_to(sensing_edges(w_ij, w_ji, w_min), p.shape[:-2] + (len(edges),))
    ibr = np.zeros(p.shape[:-2], dtype=bool)
    for idx in np.ndindex(*p.shape[:-2]):
        ibr[idx] = graphs.bearing_rank(edges[seen[idx]], n, p[idx][None]) == 3 * n - 4
    count = seen.sum(axis=-1)
    if ibr.ndim == 0:
        return bool(ibr), int(count)
    return ibr, count
