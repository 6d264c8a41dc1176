"""What the simulator node writes at the end: the recorded series, the final state (last recorded step, or
the world now), and sim_result.json with its keys and statistics."""
import json

import numpy as np

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines.record import Recorder
from bearing_as_sim.engines.world import World
from bearing_as_sim.ros.results import Results, sim_result

RUN = {"status": "completed", "error": "", "fault": None, "mode": "lockstep", "method": "as", "n": 4,
       "graph": "cycle", "edges": [], "rate_hz": 50.0, "dt": 0.02, "rounds": 1}


def _world():
    p = Params(n=4, duration=0.1, dt=0.02)
    return World(make_graph("cycle", 4), p, 0), p


def test_recorded_steps_and_final_state():
    world, p = _world()
    res = Results(Recorder(4, record_every=2), steps_total=p.steps, dt=p.dt)
    p_hat = np.array(world.p_hat0)
    final0 = res.final(world, p_hat)                       # nothing recorded yet: the world now
    assert final0["estimation_error"] == world.metrics(p_hat)["estimation_error"]
    seen = []
    for t in range(p.steps + 1):
        u = np.full((4, 3), 0.1 * (t + 1))
        m = res.step(t, u, world, p_hat, np.full(4, 0.5))
        seen.append(m is not None)
        if m is not None:
            assert m == world.metrics(p_hat)
        if t < p.steps:
            world.step(u)
    assert seen == [True, False, True, False, True, True]  # every 2nd step and t = T
    final = res.final(world, p_hat)
    rows = res.record.arrays()
    assert final["formation_error"] == rows["formation_error"][-1]
    assert final["peak_speed"] == np.sqrt(3) * 0.1 * (p.steps + 1)
    np.testing.assert_array_equal(final["p_final"], world.p)


def test_sim_result_keys_and_counts(tmp_path):
    world, p = _world()
    res = Results(Recorder(4), p.steps, p.dt)
    p_hat = np.array(world.p_hat0)
    res.step(0, np.zeros((4, 3)), world, p_hat, np.array([0.5, np.nan, 0.5, 0.5]))
    out = sim_result(run=RUN, step=5, steps_total=p.steps, dt=p.dt, wall=0.5, final=res.final(world, p_hat),
                     rejected=np.array([0, 2, 0, 1]), missed=np.array([1, 0, 0, 1]), missed_steps=[1, 3],
                     latency_s=[0.001, 0.003], tick_late_s=[], sim_overruns=0,
                     lambda4_hat=np.array([0.5, np.nan, 0.5, 0.5]), odometry_missing=np.array([0, 0, 3, 1]))
    assert list(out)[:len(RUN)] == list(RUN)
    assert out["steps"] == 5 and out["sim_time_s"] == 5 * p.dt and out["steps_per_s"] == 10.0
    assert out["rejected_messages"] == 3 and out["rejected_by_drone"] == [0, 2, 0, 1]
    assert out["odometry_missing"] == 4 and out["odometry_missing_by_drone"] == [0, 0, 3, 1]
    assert out["missed_deadlines"] == 2 and out["missed_deadline_rate"] == 2 / 20
    assert out["missed_steps_histogram_s"] == {0: 2}
    assert out["latency_ms"]["count"] == 2 and abs(out["latency_ms"]["mean"] - 2.0) < 1e-12
    assert out["tick_lateness_ms"]["count"] == 0 and out["lambda4_hat_final"] == [0.5, None, 0.5, 0.5]
    res.write(str(tmp_path / "o"), out)
    back = json.loads((tmp_path / "o" / "sim_result.json").read_text())
    assert back["p_hat_final"] == np.asarray(p_hat).tolist() and back["missed_steps_histogram_s"] == {"0": 2}
    assert not (tmp_path / "o" / "sim_result.json.tmp").exists()
    assert np.load(tmp_path / "o" / "series.npz")["t"].shape == (1,)


def test_keep_up_verdict_names_the_part_that_was_behind():
    from bearing_as_sim.ros.results import keep_up_verdict
    base = {"mode": "realtime", "steps": 1000, "dt": 0.02}
    assert keep_up_verdict({**base, "missed_deadline_rate": 0.004, "sim_overruns": 3}) is None
    agents = keep_up_verdict({**base, "missed_deadline_rate": 0.54, "sim_overruns": 2})
    assert agents.startswith("realtime: could not keep up at 50 Hz: 54.0 % of deadlines missed")
    assert "behind: the agents" in agents and "\n" not in agents
    sim = keep_up_verdict({**base, "missed_deadline_rate": 0.002, "sim_overruns": 40})
    assert "behind: the simulator (40 of 1000 ticks overran)" in sim
    assert keep_up_verdict({**base, "mode": "lockstep", "missed_deadline_rate": 0.9}) is None
    assert keep_up_verdict({**base, "missed_deadline_rate": None, "sim_overruns": None}) is None
