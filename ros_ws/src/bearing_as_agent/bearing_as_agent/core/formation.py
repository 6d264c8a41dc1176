"""Formation tasks: the oriented task of the paper, the yaw-free task, and the rotating reference
(docs/method.md, "Formation tasks").

Oriented task (the paper's): V = 1/2 sum_{(i,j) in E} |p_hat_ij - p^d_ij|^2, p_hat_ij = p_hat_i - p_hat_j; its
gradient a_i = dV/dp_hat_i and the CLF terms b_i are core.qp_clf.formation_terms (sum_i b_i = gamma V).

Yaw-free task: V_yf = min_theta 1/2 sum_E |p_hat_ij - R_z(theta) p^d_ij|^2, R_z(theta) = [[c, -s], [s, c]] on xy.
Expanding, V(theta) = const - (cos(theta) A + sin(theta) B) with
    A = sum_E (x_ij x^d_ij + y_ij y^d_ij),   B = sum_E (y_ij x^d_ij - x_ij y^d_ij),
so theta* = atan2(B, A) and V_yf = const - |(A, B)|. By the envelope theorem dV_yf/dp_hat_i is the oriented
gradient with p^d rotated by theta*: the yaw-free terms are the oriented ones against R_z(theta*) p^d.
A, B (and the scale S = sum_E |p_hat_ij,xy| |p^d_ij,xy| >= |(A, B)|) are sums over edges; each drone's local
contribution counts each of its edges half (half per end), so the sum over drones is exact.
theta* is ill-conditioned when |(A, B)| <= tol * S: the fit then keeps the last theta and counts the event
(`YawFit`). Weighted edges (edge_weight w_k) weight A, B and S alike, so theta* minimises the weighted V.

Rotating reference: p^d(t) = R_z(W t) p^d with feed-forward u_ff,i = W e_z x R_z(W t)(p^d_i - pbar^d); with
u_i = u_ff,i + v_i the oriented V against p^d(t) has V' = sum_i a_i^T v_i.
"""
from __future__ import annotations

import numpy as np

from .bearings import edge_vectors
from .params import ParamError, Params
from .qp_clf import formation_terms, formation_terms_rel

# theta* is trusted when |(A, B)| > FIT_TOL * S. |(A, B)| / S is in [0, 1] (Cauchy-Schwarz) and is invariant
# to scaling the estimates or the formation; near 0 a relative error delta of the sums turns theta* by about
# delta / (|(A, B)| / S), so 1e-3 keeps the fit out of the region where sum errors of 0.1 % swing it by a radian.
FIT_TOL = 1e-3
# A desired formation whose horizontal extent is below this fraction of its extent is a vertical line.
_VERTICAL_TOL = 1e-9


def rotate_z(v: np.ndarray, theta) -> np.ndarray:
    """R_z(theta) v for vectors v (..., K, 3) and angles theta (...) (or a scalar)."""
    theta = np.asarray(theta, dtype=float)
    c = np.cos(theta)[..., None]
    s = np.sin(theta)[..., None]
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast_shapes(c.shape, x.shape) + (3,))   # filled in place: no stack, no broadcast copy
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    out[..., 2] = v[..., 2]
    return out


def rotation_sums(u: np.ndarray, u_des: np.ndarray, weight: np.ndarray | None = None, scale: bool = True):
    """(A, B, S) over the K vector pairs (..., K, 3): A = sum w (u_x ud_x + u_y ud_y),
    B = sum w (u_y ud_x - u_x ud_y), S = sum w |u_xy| |ud_xy|. argmin_theta sum w |u - R_z(theta) ud|^2 is
    atan2(B, A); |(A, B)| <= S. `scale=False`: S is not needed (returned as None)."""
    ux, uy, dx, dy = u[..., 0], u[..., 1], u_des[..., 0], u_des[..., 1]
    A = ux * dx + uy * dy
    B = uy * dx - ux * dy
    if not scale:
        if weight is not None:
            A, B = A * weight, B * weight
        return A.sum(axis=-1), B.sum(axis=-1), None
    S = np.hypot(ux, uy) * np.hypot(dx, dy)
    if weight is not None:
        A, B, S = A * weight, B * weight, S * weight
    return A.sum(axis=-1), B.sum(axis=-1), S.sum(axis=-1)


def yaw_sums(p_hat: np.ndarray, p_des: np.ndarray, edges: np.ndarray, edge_weight: np.ndarray | None = None):
    """(A, B, S), each (...), from estimates (..., N, 3) and desired positions (N, 3) or (..., N, 3).
    The orientation of an edge does not matter (both of its vectors flip)."""
    return rotation_sums(edge_vectors(p_hat, edges), edge_vectors(p_des, edges), edge_weight)


def yaw_sums_i(rel_hat: np.ndarray, rel_des: np.ndarray, weight: np.ndarray | None = None):
    """One drone's local contribution (A_i, B_i, S_i) to the consensus on (A, B, S), from its edge vectors
    rel_hat = p_hat_i - p_hat_j and rel_des = p^d_i - p^d_j (..., K, 3) to its K neighbours: each edge counts
    half at each end, so sum_i (A_i, B_i, S_i) = (A, B, S) exactly."""
    A, B, S = rotation_sums(rel_hat, rel_des, weight)
    return 0.5 * A, 0.5 * B, 0.5 * S


def fit_angle(A, B, S, theta_prev, tol: float = FIT_TOL):
    """(theta, held): theta* = atan2(B, A), or theta_prev where |(A, B)| <= tol * S (ill-conditioned fit,
    including A = B = S = 0). No division."""
    A, B, S = (np.asarray(x, dtype=float) for x in (A, B, S))
    held = np.hypot(A, B) <= tol * S
    return np.where(held, theta_prev, np.arctan2(B, A)), held


class YawFit:
    """The yaw-free fit over time: the last theta (initially theta0; 0 = the oriented task) and the number
    of held (ill-conditioned) fits, per run when the sums are batched."""

    def __init__(self, theta0=0.0, tol: float = FIT_TOL):
        self.theta = np.asarray(theta0, dtype=float)
        self.tol = tol
        self.held_count = np.zeros(self.theta.shape, dtype=int)

    def step(self, A, B, S) -> np.ndarray:
        """theta for the current sums (A, B, S); holds the last one when the fit is ill-conditioned."""
        self.theta, held = fit_angle(A, B, S, self.theta, self.tol)
        self.held_count = self.held_count + held
        return self.theta


def formation_cost(p_hat: np.ndarray, p_des: np.ndarray, edges: np.ndarray,
                   edge_weight: np.ndarray | None = None) -> np.ndarray:
    """Oriented task V = 1/2 sum_E w_k |p_hat_ij - p^d_ij|^2, (...)."""
    z = edge_vectors(p_hat - p_des, edges)
    sq = np.einsum("...kx,...kx->...k", z, z)
    if edge_weight is not None:
        sq = sq * edge_weight
    return 0.5 * sq.sum(axis=-1)


def yaw_free_terms(p_hat: np.ndarray, p_des: np.ndarray, edges: np.ndarray, theta_prev=0.0,
                   tol: float = FIT_TOL, edge_weight: np.ndarray | None = None):
    """(V, a, theta, A, B) of the yaw-free task: V (...) and a (..., N, 3) are the oriented cost and gradient
    against R_z(theta) p^d, with theta = theta* or theta_prev when the fit is ill-conditioned (then V is the
    cost at the held theta, >= V_yf; at A = B = 0 every theta is a minimiser and V = V_yf)."""
    A, B, S = yaw_sums(p_hat, p_des, edges, edge_weight)
    theta, _ = fit_angle(A, B, S, theta_prev, tol)
    p_rot = rotate_z(p_des, theta)
    a, _ = formation_terms(p_hat, p_rot, edges, 1.0, edge_weight)
    return formation_cost(p_hat, p_rot, edges, edge_weight), a, theta, A, B


def yaw_free_terms_i(rel_hat: np.ndarray, rel_des: np.ndarray, theta, gamma: float):
    """One drone's (a_i (..., 3), b_i (...)) of the yaw-free task from its edge vectors rel_hat = p_hat_i -
    p_hat_j, rel_des = p^d_i - p^d_j (..., K, 3) and theta (...) from its fit of the consensus sums (A, B, S)."""
    return formation_terms_rel(rel_hat - rotate_z(rel_des, theta), gamma)


def desired_at(p_des: np.ndarray, W: float, t) -> np.ndarray:
    """Rotating reference p^d(t) = R_z(W t) p^d, (..., N, 3) for times t (...)."""
    return rotate_z(p_des, W * np.asarray(t, dtype=float))


def feedforward(p_des: np.ndarray, W: float, t) -> np.ndarray:
    """u_ff,i = W e_z x R_z(W t)(p^d_i - pbar^d), (..., N, 3): the velocity of the rigid rotation of the
    centred reference (the centroid does not move)."""
    q = desired_at(p_des - p_des.mean(axis=-2, keepdims=True), W, t)
    return W * np.stack([-q[..., 1], q[..., 0], np.zeros_like(q[..., 2])], axis=-1)


def check_formation_task(params: Params, p_des: np.ndarray) -> None:
    """Raise ParamError (one line) for the yaw-free task with a desired formation on one vertical line (S = 0
    for every estimate: no rotation about z is defined); `params` itself is valid by construction."""
    if params.yaw_free:
        c = np.asarray(p_des, dtype=float)
        c = c - c.mean(axis=0)
        xy = np.max(np.hypot(c[:, 0], c[:, 1]))
        if xy <= _VERTICAL_TOL * np.max(np.linalg.norm(c, axis=1)):
            raise ParamError("formation_task yaw-free needs a desired formation with horizontal extent: all "
                             "desired points lie on one vertical line, so no rotation about z is defined")
