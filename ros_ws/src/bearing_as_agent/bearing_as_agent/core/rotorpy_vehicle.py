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

Two limits make this an autopilot rather than a bare controller (docs/method.md, "Vehicle models"). Without
them a chattering command (the paper's unbounded AS law jumps by metres per second between steps) makes
SE3Control ask for accelerations the Crazyflie cannot give (its thrust is 1.95 times its weight): the rotors
saturate, the attitude loop loses authority, a drone flips, falls, and the set-point integrated from the
command runs away from it, which the formation law then chases (a 7-drone AS run: 120 degrees of tilt at
11 s, 38 m/s commanded, a drone at z = -88 m at 20 s).
- The acceleration SE3Control demands, a = -k_p (p - x) - k_d (v - u) + g e_3, is kept in the set a real
  position controller allows: a tilt of at most TILT_MAX (30 degrees; the Crazyflie firmware's position
  controller limits roll and pitch to 20 or 30 degrees by platform; 20 would bind on the recorded AS sequence
  the lag is fitted to) and a vertical acceleration within A_Z_MAX of hover. It is applied through the flat output's
  feedforward x_ddot (F_des is affine in it), so the controller itself is RotorPy's, unchanged.
- The position set-point leads the flown position by at most LEAD_MAX on each axis (0.2 m horizontally, 0.5 m
  vertically): a command the drone cannot follow does not wind the set-point up, and SE3Control tracks the
  commanded velocity rather than a far target. A velocity-mode autopilot does the same (PX4 flies a velocity
  set-point without a position one; ArduPilot's position controllers, horizontal and vertical apart, bound the
  position error they feed back). At 0.5 m horizontally the chattering AS command kept the set-point at the
  bound, and the quadrotor accelerated toward it (k_p 0.5 m = 3.3 m/s^2 per axis) while the lag the safety
  filter assumes predicted braking; at 0.2 m that pull is at most 1.3 m/s^2.
Neither binds in the hover test nor on the recorded AS sequence at 1 m/s, so the lag's fit still holds
(tests/unit/test_core_rotorpy_vehicle.py).

RotorPy is an optional dependency, imported when a fleet is built.
"""
from __future__ import annotations

import numpy as np

from .params import ParamError

INSTALL_HINT = "pip install rotorpy==3.0.0"

G = 9.81                      # RotorPy's gravity [m/s^2]
TILT_MAX = np.radians(30.0)   # largest tilt the position loop may ask for [rad]
A_Z_MAX = 0.5 * G             # largest vertical acceleration it may ask for, up or down [m/s^2]
# largest lead of the position set-point over the flown position, per axis [m]: 0.2 m horizontally, 0.5 m
# vertically (the altitude set-point is not dragged down while a drone sinks in a hard turn; the 8 m/s
# reversals of tests/unit/test_core_rotorpy_vehicle.py sink it by up to 0.48 m, by 0.75 m at 0.2 m)
LEAD_MAX = np.array([0.2, 0.2, 0.5])
# The vehicle's filter under rotorpy (core.vehicle_cbf.filter_model, filter_distance): the fitted lag, kept at
# D_s + FILTER_MARGIN. What the lag misses of the quadrotor: SE3Control also tracks the position set-point, and
# under the unbounded AS law's chatter the set-point leads the drone by up to LEAD_MAX per axis, so the quadrotor
# keeps accelerating (k_p |x - p|, at most 1.3 m/s^2 per horizontal axis) toward its set-point while the lag
# predicts braking. Measured in process (World, 7 drones, cycle, the paper's parameters, 20 s, seeds 0-6;
# `python -m bearing_as_sim.bench vehicle-separation`; docs/method.md, "Collision avoidance for the lag"): at
# D_s + 0.2 m pairs came to 0.320 m at the least (with a 0.5 m horizontal lead limit: 0.271 m); at D_s, with
# a 0.2 m limit on every axis, to 0.250 m.
# A measured margin, not a guarantee.
FILTER_MARGIN = 0.2           # [m]


def limit_acceleration(a: np.ndarray) -> np.ndarray:
    """The demanded acceleration a (N, 3), gravity included (hover: g e_3), with its vertical part within
    A_Z_MAX of g and its horizontal part within tan(TILT_MAX) of the vertical: thrust stays upright and below
    1.5 / cos(TILT_MAX) = 1.73 weights (the Crazyflie has 1.95; the rest is the attitude loop's headroom)."""
    a = np.array(a, dtype=float)
    az = np.clip(a[:, 2], G - A_Z_MAX, G + A_Z_MAX)
    h = np.hypot(a[:, 0], a[:, 1])
    h_max = az * np.tan(TILT_MAX)
    scale = np.where(h > h_max, h_max / np.maximum(h, 1e-300), 1.0)
    a[:, :2] *= scale[:, None]
    a[:, 2] = az
    return a


def limit_lead(x_sp: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The set-points x_sp (N, 3) within LEAD_MAX of the flown positions p on each axis (per axis, so that a
    horizontal lead the drone cannot follow does not drag the altitude set-point along)."""
    return p + np.clip(x_sp - p, -LEAD_MAX, LEAD_MAX)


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
        c = self.controller
        a = -c.kp_pos * (self.p - self.x_sp) - c.kd_pos * (self.v - u) + np.array([0.0, 0.0, G])
        x_ddot = limit_acceleration(a) - a       # the feedforward that brings SE3Control's demand into the limits
        for i in range(self.n):
            flat = {"x": self.x_sp[i], "x_dot": u[i], "x_ddot": x_ddot[i], "x_dddot": zero, "x_ddddot": zero,
                    "yaw": self.yaw_sp[i], "yaw_dot": omega[i]}
            control = self.controller.update(self.t, self.states[i], flat)
            self.states[i] = self.vehicle.step(self.states[i], control, dt)
        self.x_sp = limit_lead(self.x_sp + dt * u, self.p)
        self.yaw_sp = self.yaw_sp + dt * omega
        self.t += dt
        return self.p, self.v
