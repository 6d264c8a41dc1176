"""Vehicle models: how a drone's position p_i and velocity v_i answer its velocity command u_i
(docs/method.md, "Vehicle models").

- ``integrator``: p_i' = u_i, v_i = u_i (the paper's model). Its step is the explicit Euler step every engine
  takes today, p += dt u, so that every result stays bit-identical.
- ``lag``: v_i' = sat_{a_max}((u_i - v_i)/tau), p_i' = v_i, a first-order velocity lag with an acceleration
  limit; sat_{a_max}(a) = a min(1, a_max/|a|) clips the Euclidean norm of the 3-vector a (a real autopilot
  limits the tilt, hence the norm of the horizontal-plus-vertical acceleration, not each axis).

Discretization of ``lag``: the exact solution of the ODE over one step with u held constant (zero-order hold),
not an Euler step. With u fixed, e = u - v keeps its direction, so the flow has two phases: while
|e| > tau a_max the drone accelerates at a_max along e (v linear, p quadratic in t) for
t_s = (|e| - tau a_max)/a_max; then the exponential phase, e(t) = e(t_s) exp(-(t - t_s)/tau), with
p advanced by the exact integral of v, u t - tau (1 - exp(-t/tau)) e. Both phases are closed forms, so the step
is exact for any dt and unconditionally stable (|e| never grows), and p is advanced consistently with v.

Every model has one verb, ``step(p, v, u, dt) -> (p, v)``, over arrays with leading axes runs, then drones,
then 3 (any leading shape). The defaults of tau and a_max are fitted to RotorPy's Crazyflie flown by its own
SE3 controller (bench/vehicle_fit.py; docs/method.md gives the fit and its residual).
"""
from __future__ import annotations


import numpy as np

from .params import A_MAX_DEFAULT, TAU_DEFAULT, VEHICLES, ParamError, Params, check_field

# VEHICLES, TAU_DEFAULT and A_MAX_DEFAULT (the lag's defaults fitted to RotorPy) live with the other parameters.
# The core models, which make_vehicle builds and the batched engine flies; "rotorpy" is core/rotorpy_vehicle.py's.
MODELS = ("integrator", "lag")


def check_lag(tau: float, a_max: float) -> None:
    """One-line ParamError naming the field when tau or a_max is not a finite positive number (Params' rule)."""
    for name, value in (("vehicle_tau", tau), ("a_max", a_max)):
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name} must be a positive finite number, got {value!r}", name) from None
        check_field(name, x)


def _norm(x: np.ndarray) -> np.ndarray:
    """|x| over the last axis (3), keepdims."""
    return np.sqrt(np.sum(x * x, axis=-1, keepdims=True))


class Integrator:
    """p' = u: the explicit Euler step of every engine, p + dt u (bit for bit); the flown velocity is u."""

    name = "integrator"

    def step(self, p: np.ndarray, v: np.ndarray, u: np.ndarray, dt: float):
        return p + dt * u, np.array(u, dtype=float, copy=True)

    def acceleration(self, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """An integrator has no acceleration to speak of (v jumps to u): zeros."""
        return np.zeros(np.broadcast_shapes(np.shape(v), np.shape(u)))


class Lag:
    """v' = sat_{a_max}((u - v)/tau), p' = v, stepped exactly under a zero-order hold of u (module docstring)."""

    name = "lag"

    def __init__(self, tau: float = TAU_DEFAULT, a_max: float = A_MAX_DEFAULT):
        check_lag(tau, a_max)
        self.tau, self.a_max = float(tau), float(a_max)

    def acceleration(self, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """v' at the start of a step, sat_{a_max}((u - v)/tau) (norm of the 3-vector clipped)."""
        a = (np.asarray(u, float) - v) / self.tau
        n = _norm(a)
        return a * np.minimum(1.0, self.a_max / np.where(n > 0, n, 1.0))

    def step(self, p: np.ndarray, v: np.ndarray, u: np.ndarray, dt: float):
        tau, am = self.tau, self.a_max
        u = np.asarray(u, float)
        e = u - v
        n = _norm(e)
        ehat = e / np.where(n > 0, n, 1.0)
        # saturated phase: |e| falls at a_max until it reaches tau a_max, for t1 = min(t_s, dt)
        t1 = np.clip((n - tau * am) / am, 0.0, dt)
        v1 = v + (am * t1) * ehat
        p1 = p + v * t1 + (0.5 * am * t1 * t1) * ehat
        # exponential phase for the rest of the step
        t2 = dt - t1
        decay = np.exp(-t2 / tau)
        e1 = u - v1
        return p1 + u * t2 - (tau * (1.0 - decay)) * e1, u - decay * e1


def vehicle_of(params: Params):
    """The core model a run's Params fly in the core engines: Integrator or Lag(vehicle_tau, a_max); "rotorpy"
    is refused here (core/rotorpy_vehicle.py flies it)."""
    return make_vehicle(params.vehicle, params.vehicle_tau, params.a_max)


def make_vehicle(name: str, tau: float = TAU_DEFAULT, a_max: float = A_MAX_DEFAULT):
    """The core model called `name` ("integrator" | "lag"); "rotorpy" lives in core/rotorpy_vehicle.py."""
    if name == "integrator":
        return Integrator()
    if name == "lag":
        return Lag(tau, a_max)
    if name == "rotorpy":
        raise ParamError("vehicle 'rotorpy' is not a core model: use core.rotorpy_vehicle.RotorPyFleet")
    raise ParamError(f"vehicle must be one of {', '.join(VEHICLES)}, got {name!r}")
