"""N Crazyflies, each a RotorPy `Multirotor` (crazyflie_params) flown by RotorPy's own `SE3Control`, driven by
a velocity command (docs/method.md, "Vehicle models").

The agent's command per drone is a velocity u_i and a yaw rate omega_i. The SE3 controller tracks a flat
output, so the command becomes one: x_dot = u_i, a position set-point x integrated from u_i (it starts at
the drone's initial position and is advanced by dt u_i after each step), x_ddot = 0 (and higher
derivatives), yaw integrated from omega_i and yaw_dot = omega_i. The controller runs once a step and its
motor-speed command is held over the step while `Multirotor.step` integrates the rigid body, the rotors'
first-order lag and the rotor drag (solve_ivp, RK45); this is how RotorPy's own simulate() runs at its
t_step (default 100 Hz). Both RotorPy objects hold parameters only (the state is a dict per drone), so one
of each serves every drone.

RotorPy is an optional dependency, imported when a fleet is built.
"""
from __future__ import annotations

import numpy as np

from .params import ParamError

INSTALL_HINT = "pip install rotorpy==3.0.0"


def _rotorpy():
    """(Multirotor, SE3Control, crazyflie quad_params), or a one-line ParamError saying what to install."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        raise ParamError(f"vehicle 'rotorpy' needs RotorPy: {INSTALL_HINT}") from None
    return Multirotor, SE3Control, quad_params


def check_available() -> None:
    """A one-line ParamError saying what to install when RotorPy is not importable (checked before a run)."""
    _rotorpy()


def hover_rotor_speed(quad_params) -> float:
    """Rotor speed [rad/s] at which the four rotors carry the weight, sqrt(m g / (4 k_eta))."""
    return float(np.sqrt(quad_params["mass"] * 9.81 / (quad_params["num_rotors"] * quad_params["k_eta"])))


class RotorPyFleet:
    """N Crazyflies at rest, hovering at positions p0 (N, 3) with yaws psi0 (N,) [rad].
    step(u (N, 3), omega (N,), dt) advances every drone by dt; the flown state is in p, v, psi (arrays)."""

    def __init__(self, p0: np.ndarray, psi0: np.ndarray | None = None):
        Multirotor, SE3Control, quad_params = _rotorpy()
        p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
        self.n = len(p0)
        psi0 = np.zeros(self.n) if psi0 is None else np.asarray(psi0, dtype=float).reshape(self.n)
        w_hover = hover_rotor_speed(quad_params)
        start = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
                 "wind": np.zeros(3), "rotor_speeds": np.full(quad_params["num_rotors"], w_hover)}
        self.vehicle = Multirotor(quad_params, initial_state=start)
        self.controller = SE3Control(quad_params)
        self.states = []
        for i in range(self.n):
            half = 0.5 * psi0[i]
            self.states.append(dict(start, x=p0[i].copy(),
                                    q=np.array([0.0, 0.0, np.sin(half), np.cos(half)])))
        self.x_sp = p0.copy()           # position set-points, integrated from the commands
        self.yaw_sp = psi0.copy()
        self.t = 0.0

    @property
    def p(self) -> np.ndarray:
        return np.array([s["x"] for s in self.states])

    @property
    def v(self) -> np.ndarray:
        return np.array([s["v"] for s in self.states])

    @property
    def psi(self) -> np.ndarray:
        """Heading: the yaw of the body x axis in the world frame."""
        q = np.array([s["q"] for s in self.states])      # [i, j, k, w]
        return np.arctan2(2 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))

    def step(self, u: np.ndarray, omega: np.ndarray | None = None, dt: float = 0.01):
        """Fly every drone for dt under the command (u_i, omega_i); returns (p, v) after the step."""
        u = np.asarray(u, dtype=float).reshape(self.n, 3)
        omega = np.zeros(self.n) if omega is None else np.asarray(omega, dtype=float).reshape(self.n)
        zero = np.zeros(3)
        for i in range(self.n):
            flat = {"x": self.x_sp[i], "x_dot": u[i], "x_ddot": zero, "x_dddot": zero, "x_ddddot": zero,
                    "yaw": self.yaw_sp[i], "yaw_dot": omega[i]}
            control = self.controller.update(self.t, self.states[i], flat)
            self.states[i] = self.vehicle.step(self.states[i], control, dt)
        self.x_sp = self.x_sp + dt * u
        self.yaw_sp = self.yaw_sp + dt * omega
        self.t += dt
        return self.p, self.v
