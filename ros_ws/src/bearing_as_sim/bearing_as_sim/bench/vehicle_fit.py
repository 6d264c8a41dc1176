"""Fit the `lag` vehicle model to RotorPy's Crazyflie: `python -m bearing_as_sim.bench vehicle-fit [--dt 0.01]`.

Data: RotorPy (core/rotorpy_vehicle.py: crazyflie_params, SE3Control, velocity command with an integrated
position set-point) flown from hover through (a) velocity steps of several amplitudes and directions, 3 s
each, and (b) a recorded AS command sequence (one drone's filtered commands from the centralized engine,
`record_as_commands`; `--commands FILE` reads a saved one, `--record FILE` saves one). The models are flown
through the same commands and fitted by least squares on the velocity (scipy's least_squares), the two data
sets weighted equally:

- `lag` (core/vehicle.py): v' = sat_{a_max}((u - v)/tau)          parameters tau, a_max
- `pd`: the same with the position set-point's error fed back, v' = sat_{a_max}((u - v)/tau + w^2 (x - p)),
  x' = u (a second-order model: natural frequency w, damping 1/(2 w tau)); flown here by sub-stepped Euler.

Prints the fitted values, the RMS and largest velocity error on each data set, the RotorPy step response
(overshoot, peak time, peak acceleration) and RotorPy's cost per drone and step; ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bearing_as_sim.cli import common as cli_common

STEP_AMPLITUDES = (0.25, 0.5, 1.0, 1.5)          # [m/s]
STEP_DIRECTIONS = ((1.0, 0.0, 0.0), (0.7071067811865476, 0.7071067811865476, 0.0), (0.0, 0.0, 1.0))
STEP_SECONDS = 3.0
AS_SECONDS = 8.0


def record_as_commands(seconds: float = AS_SECONDS, graph: str = "cycle", seed: int = 0, drone: int = 0,
                       u_max: float = 1.0, dt: float = 0.01) -> np.ndarray:
    """(K, 3) commands u_i(t_k) of one drone of an AS run of the centralized engine (after the speed limit and
    the CBF), the paper's parameters with the vehicle profile's speed limit."""
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.centralized import BatchSim
    from bearing_as_sim.engines.contract import resolve_record_every

    P = Params(u_max=u_max, dt=dt, duration=seconds)
    sim = BatchSim([make_graph(graph, P.n)], ["as"], [seed], P, resolve_record_every(P, None))
    out = []
    for _ in range(int(round(seconds / dt))):
        sim.step()
        out.append(sim.u[0, drone].copy())
    return np.array(out)


def step_commands(dt: float) -> np.ndarray:
    """(D, K, 3) velocity steps from hover: every amplitude along every direction."""
    K = int(round(STEP_SECONDS / dt))
    return np.array([np.broadcast_to(a * np.array(d), (K, 3)) for d in STEP_DIRECTIONS for a in STEP_AMPLITUDES])


def fly_rotorpy(U: np.ndarray, dt: float):
    """RotorPy's velocities and positions (D, K, 3) after each step of the commands U (D, K, 3), one Crazyflie
    per sequence (all in one fleet, each at its own start far from the others: they do not interact)."""
    from bearing_as_agent.core.rotorpy_vehicle import RotorPyFleet

    D, K, _ = U.shape
    fleet = RotorPyFleet(np.zeros((D, 3)))
    V, P = np.empty_like(U), np.empty_like(U)
    for k in range(K):
        P[:, k], V[:, k] = fleet.step(U[:, k], None, dt)
    return V, P


def fly_lag(tau: float, a_max: float, U: np.ndarray, dt: float):
    """The core lag model's velocities and positions (D, K, 3) under U (D, K, 3), from rest."""
    from bearing_as_agent.core.vehicle import Lag

    model = Lag(tau, a_max)
    p = np.zeros(U.shape[:1] + (3,))
    v = np.zeros_like(p)
    V, P = np.empty_like(U), np.empty_like(U)
    for k in range(U.shape[1]):
        p, v = model.step(p, v, U[:, k], dt)
        P[:, k], V[:, k] = p, v
    return V, P


def fly_pd(tau: float, w: float, a_max: float, U: np.ndarray, dt: float, sub: int = 10):
    """The second-order `pd` model (module docstring), semi-implicit Euler with `sub` sub-steps a step."""
    p = np.zeros(U.shape[:1] + (3,))
    v, x = np.zeros_like(p), np.zeros_like(p)
    V, P = np.empty_like(U), np.empty_like(U)
    h = dt / sub
    for k in range(U.shape[1]):
        u = U[:, k]
        for _ in range(sub):
            a = (u - v) / tau + w * w * (x - p)
            n = np.linalg.norm(a, axis=-1, keepdims=True)
            a = a * np.minimum(1.0, a_max / np.where(n > 0, n, 1.0))
            v = v + h * a
            p = p + h * v
            x = x + h * u
        P[:, k], V[:, k] = p, v
    return V, P


def _errors(V, Vr):
    e = np.linalg.norm(V - Vr, axis=-1)
    return {"rms": float(np.sqrt(np.mean(e ** 2))), "max": float(e.max())}


def fit(fly, x0, lower, upper, groups, dt):
    """Least squares on the velocity over the groups [(U, V_rotorpy)], each weighted by 1/sqrt(samples)."""
    from scipy.optimize import least_squares

    def residual(x):
        return np.concatenate([((fly(*x, U, dt)[0] - Vr) / np.sqrt(Vr[..., 0].size)).ravel()
                               for U, Vr in groups])

    sol = least_squares(residual, x0, bounds=(lower, upper), x_scale="jac")
    return sol.x


def step_response(V: np.ndarray, dt: float, amplitude: float) -> dict:
    """Overshoot, peak time, 2 %-settling time and peak acceleration of a step response V (K, 3) along x."""
    vx = V[:, 0]
    k = int(np.argmax(vx))
    outside = np.nonzero(np.abs(vx - amplitude) > 0.02 * amplitude)[0]
    acc = np.linalg.norm(np.diff(np.vstack([np.zeros(3), V]), axis=0), axis=-1) / dt
    return {"overshoot": float(vx[k] / amplitude - 1.0), "peak_time_s": (k + 1) * dt,
            "settling_time_s": float((outside[-1] + 2) * dt) if outside.size else dt,
            "peak_acceleration": float(acc.max())}


def step_cost(n: int = 7, steps: int = 200, dt: float = 0.01) -> float:
    """RotorPy's wall time per drone and step [s] (n drones flying a constant command)."""
    from bearing_as_agent.core.rotorpy_vehicle import RotorPyFleet

    fleet = RotorPyFleet(np.arange(n)[:, None] * np.array([1.0, 0.0, 0.0]))
    u = np.tile([0.5, -0.2, 0.1], (n, 1))
    fleet.step(u, None, dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        fleet.step(u, None, dt)
    return (time.perf_counter() - t0) / (steps * n)


def build_parser():
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench vehicle-fit", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dt", type=float, default=0.01, help="step [s] (default 0.01)")
    p.add_argument("--commands", default=None, metavar="FILE",
                   help="a saved AS command sequence (.npz with u, dt); default: record one now")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="save the recorded AS command sequence (u, dt and its provenance) and exit")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    if not (a.dt > 0 and np.isfinite(a.dt)):
        raise cli_common.CliError(f"--dt must be > 0, got {a.dt}")
    if a.record:
        u = record_as_commands(dt=a.dt)
        np.savez_compressed(a.record, u=u, dt=a.dt, graph="cycle", seed=0, drone=0, u_max=1.0)
        print(f"saved {len(u)} commands to {a.record}")
        return 0
    if a.commands:
        with np.load(a.commands) as f:
            u_as, dt = f["u"], float(f["dt"])
        if dt != a.dt:
            raise cli_common.CliError(f"{a.commands} was recorded at dt = {dt}, not --dt {a.dt}")
    else:
        u_as = record_as_commands(dt=a.dt)
    dt = a.dt
    U_steps, U_as = step_commands(dt), u_as[None]
    t0 = time.perf_counter()
    V_steps, _ = fly_rotorpy(U_steps, dt)
    V_as, P_as = fly_rotorpy(U_as, dt)
    print(f"RotorPy flown: {U_steps.shape[0]} steps + 1 AS sequence in {time.perf_counter() - t0:.1f} s",
          flush=True)
    groups = [(U_steps, V_steps), (U_as, V_as)]
    i1 = STEP_AMPLITUDES.index(1.0)
    report = {"dt": dt, "rotorpy_step_1ms_x": step_response(V_steps[i1], dt, 1.0)}
    lag = fit(fly_lag, [0.2, 2.0], [1e-3, 1e-2], [5.0, 100.0], groups, dt)
    pd = fit(fly_pd, [0.25, 2.5, 5.0], [1e-3, 0.0, 1e-2], [5.0, 50.0, 100.0], groups, dt)
    models = {"lag": (fly_lag, lag, ("tau", "a_max")), "pd": (fly_pd, pd, ("tau", "w", "a_max"))}
    for name, (fly, x, names) in models.items():
        row = dict(zip(names, map(float, x)))
        row["steps"] = _errors(fly(*x, U_steps, dt)[0], V_steps)
        Vm, Pm = fly(*x, U_as, dt)
        row["as_sequence"] = _errors(Vm, V_as)
        row["as_sequence"]["position_max"] = float(np.linalg.norm(Pm - P_as, axis=-1).max())
        row["step_1ms_x"] = step_response(fly(*x, U_steps[i1:i1 + 1], dt)[0][0], dt, 1.0)
        report[name] = row
        print(f"{name}: " + ", ".join(f"{k} = {row[k]:.4g}" for k in names)
              + f" | velocity error steps rms {row['steps']['rms']:.3f} max {row['steps']['max']:.3f} m/s"
              + f" | AS sequence rms {row['as_sequence']['rms']:.3f} max {row['as_sequence']['max']:.3f} m/s,"
              + f" position max {row['as_sequence']['position_max']:.3f} m"
              + f" | 1 m/s step overshoot {100 * row['step_1ms_x']['overshoot']:.0f} %")
    r = report["rotorpy_step_1ms_x"]
    print(f"RotorPy 1 m/s step: overshoot {100 * r['overshoot']:.0f} % at {r['peak_time_s']:.2f} s, "
          f"settles (2 %) in {r['settling_time_s']:.2f} s, peak acceleration {r['peak_acceleration']:.2f} m/s^2")
    report["rotorpy_s_per_drone_step"] = step_cost(dt=dt)
    print(f"RotorPy cost: {1e3 * report['rotorpy_s_per_drone_step']:.2f} ms per drone and step")
    print(json.dumps(report))
    return 0
