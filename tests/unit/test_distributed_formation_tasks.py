"""The formation tasks in the per-drone controller (distributed/agent.py): with exact consensus estimates the
Agent's yaw-free terms and rotating-reference input are the centralized formulas (core/formation.py); the
consensus on (A, B) tracks the exact sums; bad tasks are one-line errors; the oriented task is untouched."""
import math
import subprocess
import sys

import numpy as np
import pytest

from bearing_as_agent.core import formation as FT
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.core.scenario import circle_formation
from bearing_as_agent.distributed.agent import CH_YAW, CONSENSUS_LAYOUT, N_CONSENSUS, consensus_channels, make_agent
from bearing_as_sim.engines.distributed import simulate
from bearing_as_sim.engines.world import World


def _agents(graph, params, p_hat, method="clf"):
    return [make_agent(graph, i, params, p_hat[i], method=method) for i in range(graph.n)]


def _place(agent, p_hat, t):
    """Put the agent at step t with estimates p_hat (N, 3) of itself and its neighbours."""
    agent.p_hat = p_hat[agent.i].tolist()
    agent._p_hat_nbrs = [p_hat[j].tolist() for j in agent.nbrs]
    agent.t = t


def test_layout_has_the_yaw_channels_once():
    assert N_CONSENSUS == len(CONSENSUS_LAYOUT) == 10
    assert CONSENSUS_LAYOUT[CH_YAW:CH_YAW + 3] == ("yaw_A", "yaw_B", "yaw_S")
    assert CH_YAW + 3 == N_CONSENSUS   # last, so that the other tasks carry a prefix of the layout


def test_only_the_yaw_free_task_carries_the_yaw_channels():
    g = make_graph("cycle", 7)
    p_hat = np.arange(21.0).reshape(7, 3)
    for task, K in (({}, 7), ({"rotation_rate": 0.2}, 7), ({"formation_task": "yaw-free"}, 10)):
        P = Params(**task)
        assert consensus_channels(P.yaw_free) == K
        agents = _agents(g, P, p_hat)
        first = [a.initial_message() for a in agents]
        for a in agents:
            assert a.n_consensus == a.inbox.n_consensus == a.cons.K == K
            assert len(first[a.i].consensus) == K + (K + 1) * len(a.cons.up)
            a.inbox.accept([m for m in first if m.sender in a.nbrs])
            assert a.inbox.rejected_total == 0


@pytest.mark.parametrize("graph_name", ["cycle", "line", "rbr", "complete"])
def test_yaw_free_terms_with_exact_consensus_equal_the_centralized_formula(graph_name):
    rng = np.random.default_rng(5)
    g = make_graph(graph_name, 7)
    P = Params(formation_task="yaw-free")
    p_des = circle_formation(7, P.formation_radius)
    p_hat = FT.rotate_z(p_des, 1.1) + rng.normal(scale=0.5, size=(7, 3))
    agents = _agents(g, P, p_hat)
    A, B, S = FT.yaw_sums(p_hat, p_des, g.edges)
    V, a_ref, theta, _, _ = FT.yaw_free_terms(p_hat, p_des, g.edges)
    assert abs(theta - 1.1) < 0.5                       # the instance is a real rotation, not theta = 0
    local = []
    bs = []
    for ag in agents:
        _place(ag, p_hat, t=1)
        ag.cons.z[CH_YAW:CH_YAW + 3] = [A / 7, B / 7, S / 7]     # exact averages
        a, b = ag._formation_terms()
        np.testing.assert_allclose(a, a_ref[ag.i], rtol=0, atol=1e-12)
        assert ag.theta == pytest.approx(float(theta), abs=1e-14)
        local.append(ag._yaw_raw)
        bs.append(b)
    np.testing.assert_allclose(np.sum(local, axis=0), [A, B, S], rtol=1e-12)   # the inputs sum to the sums
    assert sum(bs) == pytest.approx(P.gamma * float(V), rel=1e-12)              # sum b_i = gamma V_yf


def test_yaw_free_held_fit_keeps_theta_and_counts():
    g = make_graph("cycle", 7)
    P = Params(formation_task="yaw-free")
    p_hat = np.zeros((7, 3))
    ag = _agents(g, P, p_hat)[0]
    _place(ag, p_hat + np.arange(7)[:, None] * [0.0, 0.0, 1.0], t=1)
    ag.yaw_fit.theta = np.asarray(0.4)
    ag.cons.z[CH_YAW:CH_YAW + 3] = [0.0, 0.0, 0.0]
    ag._formation_terms()
    assert ag.theta == 0.4 and ag.yaw_held_count == 1


def test_rotating_reference_input_with_exact_sums_is_the_centralized_one():
    """CLF-only: u_i = -max(0, S_num/S_den) a_i + u_ff,i, then the speed limit (the centralized order)."""
    rng = np.random.default_rng(2)
    g = make_graph("rbr", 7)
    W, step = 0.3, 250
    for u_max in (0.0, 0.4):
        P = Params(rotation_rate=W, cbf=False, u_max=u_max)
        p_des = circle_formation(7, P.formation_radius) + [0.5, -0.2, 0.1]   # off-centre: u_ff uses pbar^d
        p_hat = rng.normal(scale=1.5, size=(7, 3))
        agents = [make_agent(g, i, P, p_hat[i], method="clf", p_des=p_des) for i in range(7)]
        t = step * P.dt
        pd_t = FT.desired_at(p_des, W, t)
        a_ref, b_ref = QP.formation_terms(p_hat, pd_t, g.edges, P.gamma)
        u_ref = QP.clf_input(a_ref, b_ref) + FT.feedforward(p_des, W, t)
        if u_max:
            sp = np.linalg.norm(u_ref, axis=-1, keepdims=True)
            u_ref = u_ref * np.minimum(1.0, u_max / sp)
            assert np.any(sp > u_max)                   # the limit acts on the sum u_ff + v
        for ag in agents:
            _place(ag, p_hat, t=step)
            ag._qp_raw = ag._qp_inputs([])
            np.testing.assert_allclose(ag._a, a_ref[ag.i], atol=1e-12)
            ag.z_qp = [float(np.sum(b_ref)) / 7, float(np.sum(a_ref * a_ref)) / 7]   # exact averages
            np.testing.assert_allclose(ag._command(), u_ref[ag.i], rtol=0, atol=1e-12)


def test_yaw_consensus_tracks_the_exact_sums():
    """Measured on the cycle (7 drones, 10 s, one round per step): the consensus estimates of (A, B) against
    the exact sums of the drones' estimates; more rounds per step track closer."""
    g = make_graph("cycle", 7)
    P = Params(formation_task="yaw-free", duration=10.0)
    errs = {}
    for rounds in (1, 4):
        r = simulate(g, P, [0], "clf", rounds=rounds)
        e, th = r["yaw_consensus_error"][0], r["yaw_angle_error"][0]
        half = len(e) // 2
        errs[rounds] = float(np.max(e[half:]))
        assert np.max(e[half:]) < 0.02 and np.max(th[half:]) < 0.05, (rounds, e[half:].max(), th[half:].max())
        assert e[-1] < 0.1 * e[1]                       # the estimates converge as the inputs settle
        assert r["yaw_fit_held_count"][0] == 0
    assert errs[4] < errs[1]


def test_yaw_free_distributed_run_is_rotation_free_and_close_to_centralized():
    from bearing_as_sim.engines.centralized import simulate as csim
    g = make_graph("cycle", 7)
    P = Params(formation_task="yaw-free", duration=10.0)
    d, c = simulate(g, P, [0], "as"), csim(g, P, [0], "as")
    assert d["formation_error_yawfree_final"][0] < 0.25 * d["formation_error_yawfree"][0][0]
    assert abs(d["formation_error_yawfree_final"][0] - c["formation_error_yawfree_final"][0]) < 0.1


def test_rotation_rate_without_centroid_and_vertical_line_are_one_line_errors():
    g = make_graph("cycle", 4)
    P = Params(n=4, rotation_rate=0.1)
    from bearing_as_agent.distributed.agent import Agent
    with pytest.raises(ParamError, match="centroid"):
        Agent(0, [1, 3], P, [0, 0, 0], {1: [1, 0, 0], 3: [0, 1, 0]}, [0, 0, 0])
    line = np.c_[np.zeros(4), np.zeros(4), np.arange(4.0)]
    Pyf = Params(n=4, formation_task="yaw-free")
    with pytest.raises(ParamError, match="vertical line"):
        make_agent(g, 0, Pyf, [0, 0, 0], p_des=line)
    with pytest.raises(ParamError, match="vertical line"):
        World(g, Pyf, 0, p_des=line)
    World(g, P, 0)                                       # the tasks themselves are accepted now


@pytest.mark.parametrize("module,extra", [
    ("bearing_as_sim.experiment", ["--backend", "distributed", "--runs", "1"]),
    ("bearing_as_sim.bringup", ["--transport", "inproc"]),
])
def test_yaw_free_with_rotation_rate_is_exit_2(module, extra, tmp_path):
    cmd = [sys.executable, "-m", module, *extra, "--formation-task", "yaw-free", "--rotation-rate", "0.1",
           "--duration", "0.1", "--out", str(tmp_path / "o")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "rotation_rate" in lines[0] and "Traceback" not in p.stderr


def test_u_max_and_bearing_noise_are_honoured_in_process():
    g = make_graph("cycle", 5)
    base = Params(n=5, duration=2.0, cbf=False)
    free = simulate(g, base, [1], "as")
    lim = simulate(g, base.replace(u_max=0.3), [1], "as")
    assert free["peak_speed"][0] > 0.3 >= lim["peak_speed"][0] - 1e-12
    # with the CBF the filtered speed may exceed u_max only on steps the filter acted
    cb = simulate(g, base.replace(u_max=0.3, cbf=True), [1], "as")
    assert cb["over_u_max_fraction"][0] <= cb["cbf_active_fraction"][0]
    noisy = simulate(g, base.replace(bearing_noise=0.02), [1], "as")
    assert abs(noisy["estimation_error_final"][0] - free["estimation_error_final"][0]) > 1e-6
    again = simulate(g, base.replace(bearing_noise=0.02), [1], "as")
    assert np.array_equal(noisy["p_final"], again["p_final"])        # the noise stream is the seed's
    assert math.isfinite(noisy["estimation_error_final"][0])
