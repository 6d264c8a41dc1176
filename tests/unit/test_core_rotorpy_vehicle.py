"""RotorPy's Crazyflie fleet (core/rotorpy_vehicle.py) and the fit of the lag model to it (bench/vehicle_fit.py):
the lag model with its fitted defaults tracks RotorPy on a recorded AS command sequence within the stated error."""
from pathlib import Path

import numpy as np
import pytest

from bearing_as_agent.core import vehicle as VH

pytest.importorskip("rotorpy", reason="RotorPy is not installed (pip install rotorpy==3.0.0)")

from bearing_as_agent.core.rotorpy_vehicle import RotorPyFleet  # noqa: E402
from bearing_as_sim.bench import vehicle_fit as FIT  # noqa: E402

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "as_commands_cycle7.npz"
# The error docs/method.md states for the lag model's defaults on this sequence (fit: 0.27 m/s, 0.18 m)
AS_VELOCITY_RMS = 0.30     # [m/s]
AS_POSITION_MAX = 0.20     # [m]


def test_fleet_hovers_and_answers_a_step_with_the_se3_controllers_overshoot():
    fleet = RotorPyFleet(np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0]]), np.array([0.0, 0.5]))
    for _ in range(50):
        p, v = fleet.step(np.zeros((2, 3)), None, 0.01)
    np.testing.assert_allclose(p, [[0.0, 0.0, 1.0], [2.0, 0.0, 1.0]], atol=1e-3)   # hover holds
    np.testing.assert_allclose(fleet.psi, [0.0, 0.5], atol=1e-3)
    V = np.array([fleet.step(np.array([[1.0, 0, 0], [0, 0, 0]]), np.array([0.0, 0.2]), 0.01)[1][0]
                  for _ in range(150)])
    r = FIT.step_response(V, 0.01, 1.0)
    assert 0.2 < r["overshoot"] < 0.6 and 0.5 < r["peak_time_s"] < 1.0
    assert fleet.psi[1] == pytest.approx(0.5 + 0.2 * 1.5, abs=0.02)      # yaw follows the integrated rate


def test_fixture_is_a_small_as_command_sequence():
    assert FIXTURE.stat().st_size < 200_000
    with np.load(FIXTURE) as f:
        u, dt = f["u"], float(f["dt"])
    assert u.shape == (800, 3) and dt == 0.01
    assert np.linalg.norm(u, axis=1).max() <= 1.0 + 1e-9      # the vehicle profile's speed limit


def test_lag_with_fitted_defaults_tracks_rotorpy_on_the_recorded_as_sequence():
    with np.load(FIXTURE) as f:
        u, dt = f["u"][None], float(f["dt"])
    V_r, P_r = FIT.fly_rotorpy(u, dt)
    V_m, P_m = FIT.fly_lag(VH.TAU_DEFAULT, VH.A_MAX_DEFAULT, u, dt)
    rms = float(np.sqrt(np.mean(np.sum((V_m - V_r) ** 2, axis=-1))))
    drift = float(np.linalg.norm(P_m - P_r, axis=-1).max())
    assert rms <= AS_VELOCITY_RMS, rms
    assert drift <= AS_POSITION_MAX, drift
    # and it is a real bound: the integrator (v = u) is much further from RotorPy
    V_i = u
    assert np.sqrt(np.mean(np.sum((V_i - V_r) ** 2, axis=-1))) > 1.5 * rms


def test_demanded_acceleration_is_kept_upright_and_within_the_tilt_and_vertical_limits():
    from bearing_as_agent.core import rotorpy_vehicle as RV
    g = RV.G
    a = np.array([[0.0, 0.0, g], [1.0, 0.5, g], [30.0, -40.0, g], [0.0, 3.0, -20.0], [5.0, 0.0, 40.0]])
    out = RV.limit_acceleration(a)
    np.testing.assert_array_equal(out[:2], a[:2])                     # within the limits: unchanged
    assert np.all(out[:, 2] >= g - RV.A_Z_MAX) and np.all(out[:, 2] <= g + RV.A_Z_MAX)
    tilt = np.arctan2(np.hypot(out[:, 0], out[:, 1]), out[:, 2])
    assert np.all(tilt <= RV.TILT_MAX + 1e-12)
    assert tilt[2] == pytest.approx(RV.TILT_MAX)                       # clipped onto the cone, same heading
    np.testing.assert_allclose(np.arctan2(out[2, 1], out[2, 0]), np.arctan2(-40.0, 30.0))


def test_set_point_lead_is_bounded_and_a_flip_cannot_run_away():
    from bearing_as_agent.core import rotorpy_vehicle as RV
    p = np.zeros((2, 3))
    x = RV.limit_lead(np.array([[0.1, 0.0, 0.0], [3.0, -4.0, 0.0]]), p)
    np.testing.assert_array_equal(x[0], [0.1, 0.0, 0.0])
    np.testing.assert_allclose(x[1], [RV.LEAD_MAX[0], -RV.LEAD_MAX[1], 0.0])
    z = RV.limit_lead(np.array([[0.0, 0.0, -3.0]]), p[:1])
    np.testing.assert_allclose(z[0], [0.0, 0.0, -RV.LEAD_MAX[2]])
    # a command the Crazyflie cannot follow (8 m/s, reversing every 0.1 s): it stays upright and near its set-point
    fleet = RotorPyFleet(np.array([[0.0, 0.0, 1.0]]))
    for k in range(200):
        fleet.step(np.array([[8.0 if (k // 10) % 2 == 0 else -8.0, 0.0, 0.0]]), None, 0.01)
        q = fleet.states[0]["q"]
        assert 1 - 2 * (q[0] ** 2 + q[1] ** 2) > np.cos(RV.TILT_MAX + np.radians(10))   # tilt within the limit + 10 deg
        assert np.all(np.abs(fleet.x_sp[0] - fleet.p[0]) <= RV.LEAD_MAX + 1e-12)
    assert abs(fleet.p[0, 2] - 1.0) < 0.5
