"""Pairwise collision avoidance that holds for the vehicle model (docs/method.md, "Vehicle models").

`integrator`: today's filter (core/cbf.py), called as is, so its results are the same bit for bit.

`lag` (v' = sat_{a_max}((u - v)/tau)): the barrier of core/cbf.py has relative degree 2 here and ignores the
acceleration limit, so it cannot hold. We use a braking-distance barrier in the manner of Wang, Ames &
Egerstedt (T-RO 2017, double integrators with bounded acceleration): for the pair (i, j) with r = p_j - p_i,
d = |r|, rhat = r/d, relative velocity w = v_j - v_i, separation rate d' = rhat^T w and gap x = d - D_s,

    h_ij = phi(x) + d',    phi(x) = min(sqrt(2 a_b x), k x),   k = gamma_c,

the closing speed must stay below what the pair can still cancel before D_s. phi's root branch is the
stopping distance at a_b per pair (half the pair's budget 2 a_b); its linear branch, on the last
x* = 2 a_b/k^2 before D_s, makes the approach to D_s exponential instead of reaching it in finite time (with
the root alone the discrete steps overshoot D_s by millimetres and the rows become infeasible). Since
phi' phi <= 2 a_b on both branches, a pair braking at a_b each keeps h_ij' >= 0 on h_ij = 0. With
d'' = rhat^T (a_j - a_i) + (|w|^2 - d'^2)/d,

    h_ij' = rhat^T (a_j - a_i) + c_ij,     c_ij = (|w|^2 - d'^2)/d + phi'(x) d',

and the condition h_ij' >= -gamma_c h_ij is split half-and-half as today: drone i alone must satisfy
rhat^T a_i <= (c_ij + gamma_c h_ij)/2 (j takes the mirror half). It is always feasible for one neighbour with
|a_i| <= a_b: braking, a_i = -a_b rhat, gives -a_b, and c_ij >= -2 a_b whenever h_ij >= 0.

Acceleration budget and the discrete step: the lag flies the acceleration only while |u - v| <= tau a_max.
Over one step of the exact zero-order-hold solution (core/vehicle.py), the unsaturated velocity change is
v(t + dt) - v = dt (u - v)/tau_d with tau_d = dt/(1 - exp(-dt/tau)) (-> tau as dt -> 0), so we write the
step's mean acceleration as a_i = (u_i - v_i)/tau_d: each pair row is a half-space in u_i,
rhat^T u_i <= rhat^T v_i + tau_d (c_ij + gamma_c h_ij)/2, and the acceleration limit is kept by the box
|u_i - v_i|_inf <= tau_d a_b with a_b = a_max tau/(tau_d sqrt 3) (the box lies inside the ball where the lag
does not saturate, and contains the ball of radius a_b: braking at a_b along any rhat is in it). Each drone
then solves the same exact small QP as today, min |u_i - u_nom_i|^2 over its pair rows and the 6 box rows
(core/cbf.solve_halfspace_qp), only when the acceleration its nominal command would fly (saturated, as the
lag flies it) violates one of its pair rows. The filter needs, from each drone j in proximity, the relative
position and the relative velocity: it stays pairwise and local.
"""
from __future__ import annotations

import math

import numpy as np

from . import cbf as CBF
from .params import Params
from .vehicle import Integrator, Lag


def filter_model(params: Params):
    """The vehicle model the safety filter assumes for a run: Integrator for "integrator" (today's CBF), the
    Lag(vehicle_tau, a_max) for "lag" and for "rotorpy" (the lag fitted to RotorPy stands for the quadrotor)."""
    if params.vehicle == "integrator":
        return Integrator()
    return Lag(params.vehicle_tau, params.a_max)


def step_tau(tau: float, dt: float) -> float:
    """tau_d = dt/(1 - exp(-dt/tau)): the unsaturated lag's velocity change over one step is dt (u - v)/tau_d."""
    return dt / -math.expm1(-dt / tau)


def braking_budget(model: Lag, dt: float) -> tuple[float, float]:
    """(tau_d, a_b): the step's time constant and the per-drone braking acceleration of the barrier."""
    tau_d = step_tau(model.tau, dt)
    return tau_d, model.a_max * model.tau / (tau_d * math.sqrt(3.0))


def barrier(rel: np.ndarray, rel_v: np.ndarray, d_safe: float, a_b: float, k: float):
    """(h, c, rhat) of the braking-distance barrier h = phi(d - D_s) + d' for rel = p_j - p_i,
    rel_v = v_j - v_i (..., K, 3); phi(x) = min(sqrt(2 a_b x), k x) (module docstring)."""
    d = np.sqrt(np.sum(rel * rel, axis=-1))
    rhat = rel / np.where(d > 0, d, 1.0)[..., None]
    ddot = np.sum(rhat * rel_v, axis=-1)
    x = d - d_safe
    root = np.sqrt(2.0 * a_b * np.maximum(x, 0.0))
    linear = k * x <= root                      # the last x* = 2 a_b / k^2 before D_s (and inside it)
    phi = np.where(linear, k * x, root)
    dphi = np.where(linear, k, a_b / np.where(linear, 1.0, root))
    h = phi + ddot
    c = (np.sum(rel_v * rel_v, axis=-1) - ddot ** 2) / np.where(d > 0, d, 1.0) + dphi * ddot
    return h, c, rhat


def lag_constraints(rel, rel_v, v_i, d_safe: float, gamma_c: float, tau_d: float, a_b: float):
    """(A (..., K, 3), b (..., K)): drone i's pair rows A u_i <= b (module docstring)."""
    h, c, rhat = barrier(rel, rel_v, d_safe, a_b, gamma_c)
    return rhat, np.sum(rhat * v_i[..., None, :], axis=-1) + 0.5 * tau_d * (c + gamma_c * h)


def box_rows(v_i: np.ndarray, half_width: float):
    """(A (..., 6, 3), b (..., 6)) of |u_i - v_i|_inf <= half_width."""
    eye = np.eye(3)
    A = np.broadcast_to(np.concatenate([eye, -eye]), v_i.shape[:-1] + (6, 3))
    return A, np.concatenate([v_i + half_width, half_width - v_i], axis=-1)


def flown_command(model: Lag, v, u, dt: float):
    """v + tau_d (mean acceleration the lag flies over the step under u), i.e. u itself when unsaturated."""
    _, v1 = model.step(np.zeros_like(v), v, u, dt)
    return v + step_tau(model.tau, dt) * (v1 - v) / dt


def lag_filter_i(model: Lag, u_nom_i, v_i, rel, rel_v, d_safe: float, gamma_c: float, dt: float, mask=None):
    """One drone's filter: u_nom_i, v_i (..., 3); rel, rel_v (..., K, 3) of the drones it senses (mask (..., K)).
    Returns (u, active, infeasible) as core/cbf.solve_halfspace_qp."""
    tau_d, a_b = braking_budget(model, dt)
    u_nom_i = np.asarray(u_nom_i, dtype=float)
    A, b = lag_constraints(rel, rel_v, v_i, d_safe, gamma_c, tau_d, a_b)
    valid = np.ones(b.shape, bool) if mask is None else np.broadcast_to(mask, b.shape)
    uf = flown_command(model, v_i, u_nom_i, dt)
    g = np.sum(A * uf[..., None, :], axis=-1) - b
    tol = 1e-9 * (1.0 + np.abs(b) + np.linalg.norm(uf, axis=-1)[..., None])
    active = np.any(valid & (g > tol), axis=-1)
    u = u_nom_i.copy()
    infeasible = np.zeros(active.shape, bool)
    if active.any():
        Ab, bb = box_rows(v_i, tau_d * a_b)
        Aall = np.concatenate([A, Ab], axis=-2)[active]
        ball = np.concatenate([b, bb], axis=-1)[active]
        vall = np.concatenate([valid, np.ones(bb.shape, bool)], axis=-1)[active]
        ua, _, fa = CBF.solve_halfspace_qp(u_nom_i[active], Aall, ball, vall)
        u[active] = ua
        infeasible[active] = fa
    return u, active, infeasible


def vehicle_cbf_filter(model, u_nom, p, v, d_safe: float, gamma_c: float, r_prox: float, dt: float):
    """Batched filter for all drones: u_nom, p, v (..., N, 3) (true positions and flown velocities). Drone i
    takes a pair row for each j with |p_j - p_i| < r_prox. Returns (u, active (..., N), infeasible (..., N)).
    With the integrator it is core/cbf.cbf_filter (v unused)."""
    if isinstance(model, Integrator):
        return CBF.cbf_filter(u_nom, p, d_safe, gamma_c, r_prox)
    if not isinstance(model, Lag):
        raise TypeError(f"no safety filter for vehicle {getattr(model, 'name', model)!r}")
    oth = CBF.other_drones(p.shape[-2])
    rel = p[..., oth, :] - p[..., :, None, :]
    rel_v = v[..., oth, :] - v[..., :, None, :]
    mask = np.sum(rel * rel, axis=-1) < r_prox ** 2
    return lag_filter_i(model, u_nom, v, rel, rel_v, d_safe, gamma_c, dt, mask)
