"""The vehicle in the engines: the batched engine, the World and the in-process distributed backend fly the
same lag; the observer integrates the measured velocity; separation and acceleration per run; the compiled
lag kernels against their numpy forms; missing odometry in the agent."""
import numpy as np
import pytest
from scipy.spatial.distance import pdist

from bearing_as_agent.core import observer as OBS
from bearing_as_agent.core import vehicle_cbf as VCBF
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.vehicle import Lag
from bearing_as_sim.engines import centralized as C
from bearing_as_sim.engines import distributed as D
from bearing_as_sim.engines.kernels import vehicle as KV
from bearing_as_sim.engines.kernels.jit import available
from bearing_as_sim.engines.world import World

LAG = dict(vehicle="lag", u_max=1.0)


def test_world_flies_what_the_batched_engine_flies():
    # the engine's filtered commands, replayed into the World: the same lag, the same positions and odometry
    P = Params(duration=2.0, **LAG)
    g = make_graph("cycle", 7)
    sim = C.BatchSim([g], ["clf"], [3], P, 50, compiled=False)
    world = World(g, P, 3)
    for _ in range(P.steps):
        sim.step()
        world.step(sim.u[0])
        np.testing.assert_array_equal(world.p, sim.p[0])
        np.testing.assert_array_equal(world.v, sim.v[0])
    m = world.measurements(2)
    np.testing.assert_array_equal(m.applied_velocity, sim.v[0, 2])
    np.testing.assert_array_equal(m.prox_rel_v, sim.v[0, list(m.prox_ids)] - sim.v[0, 2])
    p, v, psi, _ = world.odometry(2)
    np.testing.assert_array_equal(p, sim.p[0, 2]) and np.testing.assert_array_equal(v, sim.v[0, 2])
    assert np.abs(sim.v).max() > 0.05            # the lag really flew


def test_world_odometry_reports_the_wrapped_heading_rate_flown():
    """The odometry's yaw rate is the heading change over the last step, wrapped (-pi and pi are one heading),
    0 at rest at t = 0."""
    P = Params(fov=120.0, duration=1.0)
    world = World(make_graph("cycle", 7), P, 0)
    assert world.odometry(3)[3] == 0.0
    world.psi = np.array([0.1, np.pi - 0.01, -np.pi + 0.01, 0.0, 1.0, -1.0, 2.0])
    omega = np.array([2.0, 2.0, -2.0, 0.0, -1.5, 1.5, 0.5])       # drones 1 and 2 cross +-pi
    psi_before = world.psi.copy()
    world.step(np.zeros((7, 3)), omega)
    for i in range(7):
        p, v, psi, rate = world.odometry(i)
        assert psi == world.psi[i] and rate == pytest.approx(omega[i], abs=1e-9)
    assert world.psi[1] < 0 < psi_before[1] and world.psi[2] > 0 > psi_before[2]


def test_observer_integrates_the_measured_velocity():
    P = Params(duration=1.0, **LAG)
    g = make_graph("rbr", 7)
    sim = C.BatchSim([g], ["clf"], [1], P, 50, compiled=False)
    for _ in range(5):
        sim.step()
    p_hat, z, beta = sim.p_hat.copy(), None, None
    sim.measure(), sim.rates(), sim.spectrum(), sim.nominal_input(), sim.saturate(), sim.cbf(), sim.record()
    u, beta = sim.u.copy(), sim.beta_m.copy()
    _, v1 = Lag(P.vehicle_tau, P.a_max).step(sim.p, sim.v, u, P.dt)
    sim.integrate()
    expected = p_hat + P.dt * OBS.observer_rate(p_hat, v1, beta, sim.edges, P.k_e)
    np.testing.assert_allclose(sim.p_hat, expected, rtol=0, atol=1e-15)
    assert np.abs(v1 - u).max() > 1e-3           # the command is not what was flown


def test_distributed_lag_matches_the_batched_engine():
    # CLF-only differs from the centralized law only by the consensus estimate of its two sums (as with the
    # integrator, tests/unit/test_engines_distributed.py)
    P = Params(duration=3.0, **LAG)
    g = make_graph("cycle", 7)
    c = C.simulate(g, P, [0, 1], "clf")
    d = D.simulate(g, P, [0, 1], "clf")
    for key in ("formation_error", "estimation_error"):
        assert np.all(np.abs(d[key] - c[key]) < 0.05), key
    np.testing.assert_allclose(d["min_distance"], c["min_distance"], atol=0.02)
    assert np.all(d["accel_peak"] <= P.a_max * (1 + 1e-9)) and np.all(c["accel_peak"] <= P.a_max * (1 + 1e-9))
    assert np.all(d["odometry_missing_count"] == 0)


def _distances(p):
    return np.array([pdist(p[r]).min() for r in range(len(p))])


def test_min_distance_and_below_ds_steps_against_a_direct_computation():
    # no filter, a crowded start: pairs pass below d_safe
    P = Params(duration=1.0, box=1.2, min_init_dist=0.35, cbf=False, **LAG)
    g = make_graph("complete", 7)
    sim = C.BatchSim([g] * 3, ["as"] * 3, [0, 1, 2], P, 10)
    dmin, below = _distances(sim.p), (_distances(sim.p) < P.d_safe).astype(int)
    for _ in range(P.steps):
        sim.step()
        d = _distances(sim.p)
        dmin, below = np.minimum(dmin, d), below + (d < P.d_safe)
    r = sim.finish()
    np.testing.assert_allclose(r["min_distance"], dmin, rtol=1e-12)
    np.testing.assert_array_equal(r["below_ds_steps"], below)
    assert below.sum() > 0
    # the World's tracking, on the same states
    world = World(g, P, 0)
    assert world.min_distance == pytest.approx(pdist(world.p).min(), rel=1e-12)


def test_the_vehicle_filter_keeps_the_safety_distance_in_a_crowded_start():
    P = Params(duration=4.0, box=1.6, min_init_dist=0.35, **LAG)
    r = C.simulate(make_graph("rbr", 7), P, [0, 1, 2, 3], "as", record_every=10)
    assert r["min_distance"].min() >= P.d_safe
    assert np.all(r["below_ds_steps"] == 0) and r["cbf_active_fraction"].max() > 0
    # the integrator's CBF on the same lag does not hold (why the vehicle filter exists)
    assert r["accel_peak"].max() <= P.a_max * (1 + 1e-9)


def test_integrator_acceleration_is_the_commands_difference():
    P = Params(duration=0.5)
    sim = C.BatchSim([make_graph("line", 7)], ["clf"], [0], P, 10)
    u_prev, peak = np.zeros((7, 3)), 0.0
    for _ in range(P.steps):
        sim.step()
        peak = max(peak, np.linalg.norm(sim.u[0] - u_prev, axis=-1).max() / P.dt)
        u_prev = sim.u[0].copy()
    assert sim.finish()["accel_peak"][0] == pytest.approx(peak, rel=1e-12)


def test_batched_engine_refuses_rotorpy():
    P = Params(duration=0.1, vehicle="rotorpy")
    with pytest.raises(ParamError, match="rotorpy") as info:
        C.simulate(make_graph("cycle", 7), P, [0], "as")
    assert "\n" not in str(info.value)


@pytest.mark.skipif(not available(), reason="numba not installed")
def test_compiled_lag_kernels_match_numpy():
    rng = np.random.default_rng(7)
    lag = Lag()
    active = infeasible = 0
    for _ in range(20):
        p = rng.uniform(0, 1.2, (4, 7, 3))
        v = rng.normal(0, 0.7, (4, 7, 3))
        u = rng.normal(0, 1, (4, 7, 3))
        a = VCBF.vehicle_cbf_filter(lag, u, p, v, 0.3, 10.0, 2.0, 0.01)
        b = KV.lag_filter(lag, u, p, v, 0.3, 10.0, 2.0, 0.01)
        np.testing.assert_allclose(b[0], a[0], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(b[1], a[1])
        np.testing.assert_array_equal(b[2], a[2])
        active, infeasible = active + a[1].sum(), infeasible + a[2].sum()
        for x, y in zip(KV.lag_step(lag, p, v, u, 0.01), lag.step(p, v, u, 0.01)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-14)
    assert active > 50 and infeasible > 100     # both paths of the kernel were exercised


@pytest.mark.skipif(not available(), reason="numba not installed")
def test_compiled_lag_filter_solves_infeasible_instances_itself(monkeypatch):
    """Crowded, closing drones: the kernel's least-violating input (its LP solved by the vertices) equals the
    numpy filter's (scipy's LP) to 1e-12, without handing any instance to the numpy filter."""
    rng = np.random.default_rng(3)
    lag = Lag()
    cases = []
    for _ in range(6):
        p = rng.uniform(0, 0.6, (8, 7, 3))
        v = rng.normal(0, 1.0, (8, 7, 3))
        u = rng.normal(0, 1.5, (8, 7, 3))
        cases.append(((u, p, v), VCBF.vehicle_cbf_filter(lag, u, p, v, 0.3, 10.0, 2.0, 0.01)))
    assert sum(a[2].sum() for _, a in cases) > 100

    def refuse(*args, **kwargs):
        raise AssertionError("an instance was handed to the numpy filter")
    monkeypatch.setattr(VCBF, "lag_filter_i", refuse)
    for (u, p, v), a in cases:
        b = KV.lag_filter(lag, u, p, v, 0.3, 10.0, 2.0, 0.01)
        np.testing.assert_allclose(b[0], a[0], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(b[1], a[1])
        np.testing.assert_array_equal(b[2], a[2])


def _drop_odometry(monkeypatch, drone, step):
    real = World.measurements

    def measurements(self, i, **kw):
        m = real(self, i, **kw)
        if i == drone and self.steps_done == step:
            m.applied_velocity = None
        return m
    monkeypatch.setattr(World, "measurements", measurements)


def test_missing_odometry_is_counted_and_the_command_assumed(monkeypatch):
    g = make_graph("cycle", 7)
    P = Params(duration=0.3)
    ref = D.simulate(g, P, [0], "as")
    _drop_odometry(monkeypatch, 2, 7)
    out = D.simulate(g, P, [0], "as")
    assert out["odometry_missing_count"][0] == 1
    # with the integrator the drone flew its command: assuming so changes nothing
    np.testing.assert_array_equal(out["p_hat_final"], ref["p_hat_final"])
    # with the lag it does (the command is not what was flown), but only by that step's correction
    PL = P.replace(**LAG)
    monkeypatch.undo()
    ref = D.simulate(g, PL, [0], "as")
    _drop_odometry(monkeypatch, 2, 7)
    out = D.simulate(g, PL, [0], "as")
    assert out["odometry_missing_count"][0] == 1
    gap = np.abs(out["p_hat_final"] - ref["p_hat_final"]).max()
    assert 0 < gap < 0.05


def test_lag_agent_needs_the_relative_velocities(monkeypatch):
    real = World.measurements

    def measurements(self, i, **kw):
        m = real(self, i, **kw)
        m.prox_rel_v = None
        return m
    monkeypatch.setattr(World, "measurements", measurements)
    P = Params(duration=0.05, box=1.6, min_init_dist=0.35, **LAG)
    with pytest.raises(ValueError, match="prox_rel_v"):
        D.simulate(make_graph("cycle", 7), P, [0], "clf")


def test_world_flies_rotorpy():
    pytest.importorskip("rotorpy")
    P = Params(duration=0.2, vehicle="rotorpy")
    d = D.simulate(make_graph("cycle", 7), P, [0], "clf")
    assert np.all(np.isfinite(d["p_final"])) and np.abs(d["v_final"]).max() > 0
    assert d["min_distance"][0] >= P.d_safe - 0.02
