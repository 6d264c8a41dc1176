"""The agent nodes without this project's simulator (docs/recording.md, "Running an agent without this
simulator"): three real agent processes (cycle graph, realtime mode, the bringup's params.yaml) driven by a
stand-in measurement node in the test process, as a camera detector would drive them. The stand-in waits for
every agent's READY, then publishes Bearings and Proximity for each drone with strictly increasing (and not
consecutive) steps, moving the drones with the commands it gets back. Every answer (StepDone and the
TwistStamped cmd_vel) must equal what an in-process `Agent` computes from the same measurements and the
neighbour messages the node had, to 1e-9. In realtime the neighbour message an agent holds at a step
depends on arrival order, so the replica tries the few messages each neighbour published last (as the test
saw them on /drone_<j>/state) and must match one of them exactly. Finally a repeated and an older step are
ignored (no answer) while the next newer step is answered."""
import copy
import itertools
import sys
import time

import numpy as np
import pytest
import yaml
from ros_msg_helpers import bearings_msg, proximity_msg, seconds_from_stamp

N = 3
DT = 0.02              # the agents' control period (50 Hz)
STEPS = 25             # measurement steps the stand-in publishes
STRIDE = 3             # steps ..., s, s + 3, s + 6, ...: strictly increasing, not consecutive
# the stand-in's publishing period (12.5 Hz): its steps advance by STRIDE per period, 37.5 steps/s, slower than
# the agents' clocks (50 steps/s since READY), as the step window requires of a measurement source (docs/ros.md,
# "The step window")
PERIOD_S = 0.08
READY_WAIT_S = 60.0
ANSWER_WAIT_S = 20.0
QUIET_S = 2.0          # how long a repeated/older step must stay unanswered
TOL = 1e-9


def write_params(tmp_path):
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.distributed.config import DistParams
    from bearing_as_sim.cli.ros_params import ros_params_yaml

    params, graph, dist = Params(n=N, dt=DT), make_graph("cycle", N), DistParams()
    opts = {"method": "as", "mode": "realtime", "out": str(tmp_path / "run"),
            "step_timeout": 10.0, "discovery_timeout": 30.0, "record_every": 1, "quiet": True}
    text = ros_params_yaml(params, graph, dist, opts)
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path, yaml.safe_load(text)["/**"]["ros__parameters"]


def replicas(shared):
    """The in-process Agents the nodes build from the same parameters (agent_node.AgentNode)."""
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.core.scenario import initial_conditions
    from bearing_as_agent.distributed.agent import make_agent
    from bearing_as_agent.distributed.config import DistParams
    from dataclasses import fields

    params = Params.from_mapping({f.name: shared[f.name] for f in fields(Params)})
    dist = DistParams(**{f.name: shared[f.name] for f in fields(DistParams)})
    graph = make_graph(shared["graph"], N)
    p0, p_hat0 = initial_conditions(params.seed, params)
    agents = [make_agent(graph, i, params, p_hat0[i], method=shared["method"], dist=dist.replace(rounds=1),
                         seed=params.seed) for i in range(N)]
    for a in agents:
        a.initial_message()
    return agents, graph, params, p0


def measurement_msgs(i, step, t, p, nbrs, u_applied):
    from bearing_as_agent import ros_transport as rt

    rel = p[nbrs] - p[i]
    beta = rel / np.linalg.norm(rel, axis=1, keepdims=True)
    others = [j for j in range(N) if j != i]
    return (bearings_msg(i, step, t, nbrs, beta),
            proximity_msg(i, step, t, others, p[others] - p[i]))


def replay_step(agent, meas, candidates, answer):
    """Advance `agent` by one step with the neighbour messages (one candidate per neighbour) that reproduce
    `answer` (u, p_hat, lambda4_hat) to TOL; returns (agent, chosen tags) or (None, best error)."""
    best = np.inf
    for combo in itertools.product(*candidates):
        trial = copy.deepcopy(agent)
        u, _ = trial.step(meas, list(combo))
        got = np.concatenate([u, trial.p_hat, [trial.lambda4_hat]])
        both_nan = np.isnan(got) & np.isnan(answer)     # lambda4_hat is NaN until its moments are positive
        err = float(np.max(np.where(both_nan, 0.0, np.abs(got - answer))))
        err = np.inf if np.isnan(err) else err
        if err <= TOL:
            return trial, [m.tag for m in combo]
        best = min(best, err)
    return None, best


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_agents_driven_by_a_foreign_measurement_node(ros_env, rclpy_context, spawn, tmp_path):
    import rclpy
    from bearing_as_agent import ros_transport as rt
    from bearing_as_msgs.msg import Bearings, NeighborState, Proximity, StepDone
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    yaml_path, shared = write_params(tmp_path)
    agents_proc = [spawn([sys.executable, "-m", "bearing_as_agent.agent_node", "--ros-args",
                          "-r", f"__ns:=/drone_{i}", "--params-file", yaml_path], env=ros_env, name=f"drone_{i}")
                   for i in range(N)]
    agents, graph, params, p = replicas(shared)
    nbrs = [list(graph.neighbors[i]) for i in range(N)]

    node = rclpy.create_node("standin_detector", context=rclpy_context)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    sub_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    ready, done, cmds = set(), {}, {}           # done/cmds: (i, step) -> list of answers
    states = {i: [] for i in range(N)}         # every NeighborState seen, per sender

    def on_done(i, m):
        if m.status == StepDone.READY:
            ready.add(i)
        else:
            done.setdefault((i, int(m.step)), []).append(
                np.concatenate([m.velocity, m.p_hat, [m.lambda4_hat]]))

    def on_cmd(i, m):
        v = m.twist.linear
        stamp = seconds_from_stamp(m.header.stamp)
        cmds.setdefault((i, int(round(stamp / DT))), []).append(
            (m.header.frame_id, np.array([v.x, v.y, v.z]), m.twist.angular.z))

    for i in range(N):
        node.create_subscription(StepDone, rt.topic(i, "step_done"), lambda m, i=i: on_done(i, m), sub_qos)
        node.create_subscription(TwistStamped, rt.topic(i, "cmd_vel"), lambda m, i=i: on_cmd(i, m), sub_qos)
        node.create_subscription(NeighborState, rt.topic(i, "state"),
                                 lambda m, i=i: states[i].append(rt.message_from_state(m)), sub_qos)
    pub_qos = rt.qos_realtime()                 # what the agents subscribe with
    pubs = [(node.create_publisher(Bearings, rt.topic(i, "bearings"), pub_qos),
             node.create_publisher(Proximity, rt.topic(i, "proximity"), pub_qos)) for i in range(N)]

    def spin_until(pred, timeout):
        end = time.monotonic() + timeout
        while not pred() and time.monotonic() < end:
            for proc in agents_proc:
                assert proc.poll() is None, f"agent exited {proc.returncode}: {proc.stderr_text()[-2000:]}"
            ex.spin_once(timeout_sec=0.02)
        return pred()

    sent_by = {i: {} for i in range(N)}        # step -> (bearings, proximity) published for drone i

    def publish(i, step, u_applied):
        b, q = measurement_msgs(i, step, step * DT, p, nbrs[i], u_applied)
        pubs[i][0].publish(b)
        pubs[i][1].publish(q)
        sent_by[i][step] = (b, q)
        return b, q

    try:
        # like a camera detector, publish from the start: an agent ignores measurements until it is READY
        # (an agent that is READY before its neighbours may answer some of these: the replica takes them too).
        # Before the agents are READY their clocks have not started, so the stand-in holds step 0: a step
        # numbered ahead of an agent's clock is out of its window.
        step = 0
        last = time.monotonic() - PERIOD_S

        def publish_early():
            nonlocal last
            if time.monotonic() - last >= PERIOD_S:
                last = time.monotonic()
                for i in range(N):
                    publish(i, step, np.zeros(3))

        end = time.monotonic() + READY_WAIT_S
        while ready != set(range(N)) and time.monotonic() < end:
            publish_early()
            spin_until(lambda: False, 0.02)
        assert ready == set(range(N)), f"READY from {sorted(ready)} only"
        u_prev = np.zeros((N, 3))
        sent = []                                # (step, [(bearings, proximity) per drone])
        first = step + STRIDE
        for k in range(STEPS):
            step = first + STRIDE * k
            spin_until(lambda: time.monotonic() - last >= PERIOD_S, PERIOD_S)
            last = time.monotonic()
            sent.append((step, [publish(i, step, u_prev[i]) for i in range(N)]))
            assert spin_until(lambda: all((i, step) in done for i in range(N)), ANSWER_WAIT_S), \
                f"step {step}: answers from {[i for i in range(N) if (i, step) in done]} only"
            u = np.array([done[(i, step)][0][:3] for i in range(N)])
            assert np.all(np.isfinite(u))
            p = p + DT * u                    # the drones fly the commands
            u_prev = u
        # every answer once, and a cmd_vel (frame world, the same u, yaw rate 0) with each StepDone
        assert spin_until(lambda: all((i, s) in cmds for i in range(N) for s, _ in sent), ANSWER_WAIT_S)
        for i in range(N):
            for s, _ in sent:
                assert len(done[(i, s)]) == 1, (i, s)
                frame, v, yaw_rate = cmds[(i, s)][0]
                assert frame == "world" and yaw_rate == 0.0
                np.testing.assert_array_equal(v, done[(i, s)][0][:3])

        # the in-process replicas: the same measurements, and one of each neighbour's recent messages
        for i in range(N):
            agent = agents[i]
            answered = sorted(s for (j, s) in done if j == i)
            for k, s in enumerate(answered):
                assert s in sent_by[i], f"drone {i} answered step {s}, never published"
                meas = rt.measurements_from_msgs(*sent_by[i][s])
                # NeighborState tags count the sender's answered steps (0, 1, ...), not the measurement steps
                cands = [[m for m in states[j] if m.step <= k][-3:] for j in nbrs[i]]
                assert all(cands), f"drone {i} step {s}: no message of a neighbour seen"
                agent, how = replay_step(agent, meas, cands, done[(i, s)][0])
                assert agent is not None, f"drone {i} step {s}: no neighbour input reproduces the answer " \
                                          f"(closest {how:.3g})"

        # a repeated and an older step are ignored; the next newer one is answered
        s_last = sent[-1][0]
        n_before = {i: len(done[(i, s_last)]) for i in range(N)}
        for i in range(N):
            publish(i, s_last, u_prev[i])
            publish(i, s_last - 1, u_prev[i])
        spin_until(lambda: False, QUIET_S)       # a deadline with nothing expected: the negative check
        assert all(len(done[(i, s_last)]) == n_before[i] and (i, s_last - 1) not in done for i in range(N))
        for i in range(N):
            publish(i, s_last + 1, u_prev[i])
        assert spin_until(lambda: all((i, s_last + 1) in done for i in range(N)), ANSWER_WAIT_S)
    finally:
        ex.remove_node(node)
        ex.shutdown()
        node.destroy_node()
