"""Vehicle models (core/vehicle.py): the integrator is today's Euler step bit for bit; the lag model against its
closed-form step responses and against an independent ODE solver; bad input."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bearing_as_agent.core import vehicle as VH
from bearing_as_agent.core.params import ParamError


def fly(model, u_seq, dt, p0=None, v0=None):
    """Positions and velocities after each step of a (K, ..., 3) command sequence."""
    p = np.zeros(u_seq.shape[1:]) if p0 is None else p0
    v = np.zeros(u_seq.shape[1:]) if v0 is None else v0
    ps, vs = [], []
    for u in u_seq:
        p, v = model.step(p, v, u, dt)
        ps.append(p)
        vs.append(v)
    return np.array(ps), np.array(vs)


def test_integrator_is_todays_euler_step_bit_for_bit():
    rng = np.random.default_rng(0)
    p, u = rng.standard_normal((4, 7, 3)), rng.standard_normal((4, 7, 3))
    for dt in (0.01, 0.0025, 0.02):
        p1, v1 = VH.Integrator().step(p, np.zeros_like(p), u, dt)
        assert np.array_equal(p1, p + dt * u)
        assert np.array_equal(v1, u) and v1 is not u


@pytest.mark.parametrize("dt", [0.0025, 0.01, 0.02])
@pytest.mark.parametrize("tau", [0.05, 0.2, 0.5])
def test_lag_unsaturated_step_matches_closed_form(dt, tau):
    # a_max large enough never to bind: v(t) = u (1 - e^{-t/tau}), p(t) = u (t - tau (1 - e^{-t/tau}))
    u = np.array([0.6, -0.3, 0.2])
    K = int(round(1.5 / dt))
    t = dt * np.arange(1, K + 1)[:, None]
    p, v = fly(VH.Lag(tau, 1e6), np.broadcast_to(u, (K, 3)), dt)
    e = np.exp(-t / tau)
    np.testing.assert_allclose(v, u * (1 - e), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p, u * (t - tau * (1 - e)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("dt", [0.003, 0.01, 0.02])
def test_lag_saturated_step_is_a_ramp_then_the_exponential(dt):
    # |u| = 2 m/s, tau = 0.2, a_max = 2: ramp at a_max along u until |u - v| = tau a_max, i.e. for
    # t_s = (2 - 0.4)/2 = 0.8 s, then v = u - tau a_max uhat e^{-(t - t_s)/tau}
    tau, am = 0.2, 2.0
    u = np.array([1.2, -1.6, 0.0])
    uhat = u / np.linalg.norm(u)
    K = int(round(2.0 / dt))
    t = dt * np.arange(1, K + 1)
    p, v = fly(VH.Lag(tau, am), np.broadcast_to(u, (K, 3)), dt)
    ts = (np.linalg.norm(u) - tau * am) / am
    ramp = t <= ts
    speed = np.where(ramp, am * t, np.linalg.norm(u) - tau * am * np.exp(-(t - ts) / tau))
    dist = np.where(ramp, 0.5 * am * t ** 2,
                    0.5 * am * ts ** 2 + np.linalg.norm(u) * (t - ts)
                    - tau * tau * am * (1 - np.exp(-(t - ts) / tau)))
    np.testing.assert_allclose(v, speed[:, None] * uhat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p, dist[:, None] * uhat, rtol=0, atol=1e-12)
    # the norm of the 3-vector is what is clipped: the flown acceleration never exceeds a_max
    acc = np.linalg.norm(np.diff(np.vstack([np.zeros(3), v]), axis=0), axis=1) / dt
    assert acc.max() <= am * (1 + 1e-12)
    assert acc[0] == pytest.approx(am, rel=1e-12)


def test_lag_matches_an_ode_solver_under_piecewise_constant_commands():
    """Random commands held over each step, including saturated-to-unsaturated switches inside a step,
    against scipy's solve_ivp on the ODE itself, step by step."""
    rng = np.random.default_rng(3)
    tau, am, dt = 0.15, 1.5, 0.02
    model = VH.Lag(tau, am)
    p, v = rng.standard_normal(3), rng.standard_normal(3) * 0.5
    for _ in range(40):
        u = rng.standard_normal(3) * rng.choice([0.05, 0.5, 3.0])

        def f(t, s):
            a = (u - s[3:]) / tau
            n = np.linalg.norm(a)
            a = a * min(1.0, am / n) if n > 0 else a
            return np.concatenate([s[3:], a])

        sol = solve_ivp(f, (0, dt), np.concatenate([p, v]), method="DOP853", rtol=1e-12, atol=1e-13)
        p, v = model.step(p, v, u, dt)
        np.testing.assert_allclose(p, sol.y[:3, -1], rtol=0, atol=1e-10)
        np.testing.assert_allclose(v, sol.y[3:, -1], rtol=0, atol=1e-10)
        p, v = sol.y[:3, -1], sol.y[3:, -1]


def test_lag_is_batched_and_each_drone_is_its_own():
    rng = np.random.default_rng(5)
    model = VH.Lag(0.2, 2.0)
    p, v, u = (rng.standard_normal((3, 4, 3)) for _ in range(3))
    u[0, 1] *= 10.0   # one saturated drone among unsaturated ones
    P, V = model.step(p, v, u, 0.01)
    for r in range(3):
        for i in range(4):
            pi, vi = model.step(p[r, i], v[r, i], u[r, i], 0.01)
            assert np.array_equal(P[r, i], pi) and np.array_equal(V[r, i], vi)
    a = model.acceleration(v, u)
    assert np.linalg.norm(a, axis=-1).max() <= 2.0 * (1 + 1e-12)


@pytest.mark.parametrize("tau, a_max, field", [
    (0.0, 2.0, "vehicle_tau"), (-0.1, 2.0, "vehicle_tau"), (math.nan, 2.0, "vehicle_tau"),
    (math.inf, 2.0, "vehicle_tau"), ("x", 2.0, "vehicle_tau"),
    (0.2, 0.0, "a_max"), (0.2, -1.0, "a_max"), (0.2, math.nan, "a_max"), (0.2, math.inf, "a_max"),
])
def test_bad_lag_parameters_give_one_line_naming_the_field(tau, a_max, field):
    with pytest.raises(ParamError) as info:
        VH.Lag(tau, a_max)
    msg = str(info.value)
    assert msg.startswith(field) and "\n" not in msg


def test_make_vehicle():
    assert isinstance(VH.make_vehicle("integrator"), VH.Integrator)
    lag = VH.make_vehicle("lag", 0.3, 4.0)
    assert (lag.tau, lag.a_max) == (0.3, 4.0)
    with pytest.raises(ParamError, match="vehicle must be one of"):
        VH.make_vehicle("boat")


def test_rotorpy_missing_gives_one_line_saying_what_to_install(monkeypatch):
    import sys

    from bearing_as_agent.core import rotorpy_vehicle as RV
    for mod in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "rotorpy", None)       # import rotorpy -> ImportError
    with pytest.raises(ParamError) as info:
        RV.RotorPyFleet(np.zeros((2, 3)))
    assert "pip install rotorpy==3.0.0" in str(info.value) and "\n" not in str(info.value)
