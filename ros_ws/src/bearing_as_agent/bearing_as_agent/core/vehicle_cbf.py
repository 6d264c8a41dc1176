"""Pairwise collision avoidance that holds for the vehicle model (docs/method.md, "Collision avoidance for the lag").

`integrator`: today's filter (core/cbf.py), called as is, so its results are the same bit for bit.

`lag` (v' = sat_{a_max}((u - v)/tau)): the barrier of core/cbf.py has relative degree 2 here and ignores the
acceleration limit, so it cannot hold. We use a braking-distance barrier in the manner of Wang, Ames &
Egerstedt (T-RO 2017, double integrators with bounded acceleration): for the pair (i, j) with r = p_j - p_i,
d = |r|, rhat = r/d, relative velocity w = v_j - v_i, separation rate d' = rhat^T w and gap x = d - D_s,

    h_ij = phi(x) + d',    phi(x) = min(sqrt(2 a_b x), k x),   k = gamma_c,

the closing speed must stay below what the pair can still cancel before D_s. phi's root branch is the
stopping distance at a_b per drone; its linear branch, on the last x* = 2 a_b/k^2 before D_s, makes the
approach to D_s exponential instead of reaching it in finite time. phi is increasing and concave.

Discrete-time condition. The filter acts once a step and the command is held over it, so the condition is
put on the state the step reaches, not on the derivative at its start:

    h_ij(t + dt) >= exp(-gamma_c dt) h_ij(t).

(A condition h' >= -gamma_c h at the start of the step misses the change of d' and of the centripetal term
over the step, O(dt) in h' and up to ~5e-4 m/s of h per step when AS presses a pair with a tangential
relative speed of 0.5 m/s onto the barrier: measured, such pairs came 0.2 mm inside D_s.) Over one step
each drone's flight leaves its drift by dp_i = p_i(t + dt) - p_i - dt v_i and dv_i = v_i(t + dt) - v_i, and
since |v_i'| <= a_max, |dp_i| <= a_max dt^2/2 and |dv_i| <= a_max dt. With the pair's drift r0 = r + dt w,
d0 = |r0|, rhat0 = r0/d0, x0 = d0 - D_s and its deviations dr = dp_j - dp_i (|dr| <= rho_r = a_max dt^2),
dw = dv_j - dv_i (|dw| <= rho_w = 2 a_max dt), h at t + dt has the exact affine lower bound

    h(t + dt) >= h0 + G^T dr + rhat0^T dw - E,
    h0 = phi(x0) + rhat0^T w,   G = s rhat0 + (w - rhat0 rhat0^T w)/d0,
    E = (2 phi(x0) - phi(x0 + rho_r) - phi(x0 - rho_r))/2 + 2 rho_r rho_w/d0 + 3 |w| rho_r^2/(2 (d0 - rho_r)^2),

with s = (phi(x0 + rho_r) - phi(x0 - rho_r))/(2 rho_r): |r0 + dr| >= d0 + rhat0^T dr (the norm is convex)
and phi is increasing, a concave phi lies above this chord-slope line less the first term of E on
[x0 - rho_r, x0 + rho_r]; the derivative of rhat^T w in r is (w - rhat rhat^T w)/|r| and its second
derivative is at most 3 |w|/|r|^2 (the last term); |rhat(r0 + dr) - rhat0| <= 2 |dr|/d0 bounds the cross term
with dw. The condition is split half and half as today: drone i alone keeps its share,

    G^T dp_i + rhat0^T dv_i <= beta_ij = (h0 - E - exp(-gamma_c dt) h_ij)/2,

and j the mirror one (G, rhat0 change sign, beta_ij does not), so that their sum gives the condition.

Rows. While the lag does not saturate, its exact zero-order-hold step (core/vehicle.py) is affine in u:
dv_i = a1 (u_i - v_i), dp_i = a2 (u_i - v_i), a1 = 1 - exp(-dt/tau), a2 = dt - tau a1. Each share is then a
half-space in u_i, q^T u_i <= q^T v_i + beta_ij/a1 with q = rhat0 + (a2/a1) G (-> rhat as dt -> 0), and the
box |u_i - v_i|_inf <= tau a_max/sqrt 3 keeps u_i where the lag does not saturate (it lies inside the ball
|u - v| <= tau a_max and holds braking at a_b = a_max tau/(tau_d sqrt 3) along any direction, tau_d =
dt/a1). Each drone solves the same exact small QP as today, min |u_i - u_nom_i|^2 over its pair rows and the
6 box rows (core/cbf.solve_halfspace_qp), only when the step its nominal command flies (saturated or not,
exactly as the lag flies it) breaks one of its shares. The filter needs, from each drone j in proximity, the
relative position and the relative velocity: it stays pairwise and local.

Separation at the steps: h >= 0 at t and t + dt with gamma_c dt < 1 gives d(t + dt) >= D_s when d' varies
monotonically over the step (a lag's acceleration keeps its direction over a step); the closed-loop tests
check it on adversarial cases (tests/unit/test_core_vehicle_cbf.py).
"""
from __future__ import annotations

import math

import numpy as np

from . import cbf as CBF
from .params import Params
from .vehicle import Integrator, Lag


def filter_model(params: Params):
    """The vehicle model the safety filter assumes for a run: Integrator for "integrator" (today's CBF), the
    Lag(vehicle_tau, a_max) for "lag" and for "rotorpy" (the lag fitted to RotorPy stands for the quadrotor, at
    the distance filter_distance)."""
    if params.vehicle == "integrator":
        return Integrator()
    return Lag(params.vehicle_tau, params.a_max)


def filter_distance(params: Params) -> float:
    """The distance the vehicle's filter keeps: D_s, and for "rotorpy" D_s + core.rotorpy_vehicle.FILTER_MARGIN,
    what the fitted lag misses of the quadrotor's overshoot (measured there)."""
    if params.vehicle == "rotorpy":
        from .rotorpy_vehicle import FILTER_MARGIN
        return params.d_safe + FILTER_MARGIN
    return params.d_safe


def step_tau(tau: float, dt: float) -> float:
    """tau_d = dt/(1 - exp(-dt/tau)): the unsaturated lag's velocity change over one step is dt (u - v)/tau_d."""
    return dt / -math.expm1(-dt / tau)


def braking_budget(model: Lag, dt: float) -> tuple[float, float]:
    """(tau_d, a_b): the step's time constant and the per-drone braking acceleration of the barrier."""
    tau_d = step_tau(model.tau, dt)
    return tau_d, model.a_max * model.tau / (tau_d * math.sqrt(3.0))


def phi(x, a_b: float, k: float):
    """phi(x) = min(sqrt(2 a_b max(x, 0)), k x): increasing and concave (module docstring)."""
    x = np.asarray(x, dtype=float)
    return np.minimum(np.sqrt(2.0 * a_b * np.maximum(x, 0.0)), k * x)


def _norm(x):
    return np.sqrt(np.sum(x * x, axis=-1))


def barrier(rel: np.ndarray, rel_v: np.ndarray, d_safe: float, a_b: float, k: float):
    """h = phi(d - D_s) + d' of the pairs rel = p_j - p_i, rel_v = v_j - v_i (..., K, 3)."""
    d = _norm(rel)
    ddot = np.sum(rel * rel_v, axis=-1) / np.where(d > 0, d, 1.0)
    return phi(d - d_safe, a_b, k) + ddot


def step_gains(tau: float, dt: float) -> tuple[float, float]:
    """(a1, a2): the unsaturated lag's step leaves its drift by dv = a1 (u - v), dp = a2 (u - v)."""
    a1 = -math.expm1(-dt / tau)
    return a1, dt - tau * a1


def drift_bound(model: Lag, rel, rel_v, d_safe: float, a_b: float, k: float, dt: float):
    """(h0, G (..., K, 3), rhat0 (..., K, 3), E) of the exact affine lower bound on h at t + dt:
    h(t + dt) >= h0 + G^T dr + rhat0^T dw - E for every flight of the two drones (module docstring)."""
    rho_r, rho_w = model.a_max * dt * dt, 2.0 * model.a_max * dt
    r0 = rel + dt * rel_v
    d0 = _norm(r0)
    rhat0 = r0 / d0[..., None]
    x0 = d0 - d_safe
    f0, fp, fm = phi(x0, a_b, k), phi(x0 + rho_r, a_b, k), phi(x0 - rho_r, a_b, k)
    s = (fp - fm) / (2.0 * rho_r)
    wr = np.sum(rhat0 * rel_v, axis=-1)
    G = s[..., None] * rhat0 + (rel_v - rhat0 * wr[..., None]) / d0[..., None]
    E = (0.5 * (2.0 * f0 - fp - fm) + 2.0 * rho_r * rho_w / d0
         + 1.5 * _norm(rel_v) * rho_r * rho_r / (d0 - rho_r) ** 2)
    return f0 + wr, G, rhat0, E


def shares(model: Lag, rel, rel_v, d_safe: float, gamma_c: float, dt: float):
    """(G, rhat0, beta): drone i's share of each pair, G^T dp_i + rhat0^T dv_i <= beta (module docstring)."""
    _, a_b = braking_budget(model, dt)
    h0, G, rhat0, E = drift_bound(model, rel, rel_v, d_safe, a_b, gamma_c, dt)
    h = barrier(rel, rel_v, d_safe, a_b, gamma_c)
    return G, rhat0, 0.5 * (h0 - E - math.exp(-gamma_c * dt) * h)


def lag_constraints(model: Lag, rel, rel_v, v_i, d_safe: float, gamma_c: float, dt: float):
    """(A (..., K, 3), b (..., K)): drone i's pair rows A u_i <= b for an unsaturated step (module docstring)."""
    G, rhat0, beta = shares(model, rel, rel_v, d_safe, gamma_c, dt)
    a1, a2 = step_gains(model.tau, dt)
    A = rhat0 + (a2 / a1) * G
    return A, np.sum(A * v_i[..., None, :], axis=-1) + beta / a1


def box_half_width(model: Lag) -> float:
    """tau a_max/sqrt 3: the box |u - v|_inf <= this lies inside the ball where the lag does not saturate."""
    return model.tau * model.a_max / math.sqrt(3.0)


def box_rows(v_i: np.ndarray, half_width: float):
    """(A (..., 6, 3), b (..., 6)) of |u_i - v_i|_inf <= half_width."""
    eye = np.eye(3)
    A = np.broadcast_to(np.concatenate([eye, -eye]), v_i.shape[:-1] + (6, 3))
    return A, np.concatenate([v_i + half_width, half_width - v_i], axis=-1)


def flown_deviation(model: Lag, v, u, dt: float):
    """(dp, dv): how the step the lag flies under u (saturated or not) leaves its drift p + dt v, v."""
    dp, v1 = model.step(np.zeros_like(v), v, u, dt)
    return dp - dt * v, v1 - v


def lag_filter_i(model: Lag, u_nom_i, v_i, rel, rel_v, d_safe: float, gamma_c: float, dt: float, mask=None):
    """One drone's filter: u_nom_i, v_i (..., 3); rel, rel_v (..., K, 3) of the drones it senses (mask (..., K)).
    Returns (u, active, infeasible) as core/cbf.solve_halfspace_qp."""
    u_nom_i = np.asarray(u_nom_i, dtype=float)
    v_i = np.asarray(v_i, dtype=float)
    G, rhat0, beta = shares(model, rel, rel_v, d_safe, gamma_c, dt)
    valid = np.ones(beta.shape, bool) if mask is None else np.broadcast_to(mask, beta.shape)
    dp, dv = flown_deviation(model, v_i, u_nom_i, dt)
    g = np.sum(G * dp[..., None, :] + rhat0 * dv[..., None, :], axis=-1) - beta
    tol = 1e-12 * (1.0 + np.abs(beta))
    active = np.any(valid & (g > tol), axis=-1)
    u = u_nom_i.copy()
    infeasible = np.zeros(active.shape, bool)
    if active.any():
        a1, a2 = step_gains(model.tau, dt)
        A = rhat0 + (a2 / a1) * G
        b = np.sum(A * v_i[..., None, :], axis=-1) + beta / a1
        Ab, bb = box_rows(v_i, box_half_width(model))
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
