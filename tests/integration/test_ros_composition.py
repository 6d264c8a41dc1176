"""--agents-per-process K: K drones' agent nodes in one process. Lockstep runs are bit-identical for every K
(the same summary numbers and series.npz), and every node keeps its own name and namespace."""
import json

import numpy as np
import pytest

from ros_bringup_helpers import bringup_cmd, read_json

N = 5
SUMMARY_KEYS = ("steps", "lambda4_final", "estimation_error_final", "formation_error_final",
                "formation_error_yawfree_final", "peak_speed", "p_final", "p_hat_final", "rejected_messages")


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(150)
def test_lockstep_is_bit_identical_for_every_k(ros_env, spawn, tmp_path):
    args = ["--n", N, "--graph", "cycle", "--mode", "lockstep", "--duration", 1.0, "--seed", 2, "--rounds", 2,
            "--record-every", 5,
            "--step-timeout", 10]  # a loaded machine's slow step is not the point here
    ks = (1, 3, N)
    for k in ks:  # one after the other: runs on one domain would see each other's topics
        proc = spawn(bringup_cmd(tmp_path / f"k{k}", *args, "--agents-per-process", k), env=ros_env, name=f"k{k}")
        assert proc.wait(timeout=120) == 0, (k, proc.stderr_text())
    s = {k: json.loads((tmp_path / f"k{k}" / "summary.json").read_text()) for k in ks}
    for k in ks:
        assert s[k]["status"] == "completed" and s[k]["steps"] == 100
        pids = read_json(tmp_path / f"k{k}" / "processes.json")
        assert len({pids[f"drone_{i}"] for i in range(N)}) == -(-N // k)  # K drones per process
        assert len({a["pid"] for a in s[k]["agents"]}) == -(-N // k)
    for k in ks[1:]:
        for key in SUMMARY_KEYS:
            assert s[k][key] == s[1][key], (k, key)
        a, b = np.load(tmp_path / "k1" / "series.npz"), np.load(tmp_path / f"k{k}" / "series.npz")
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key], equal_nan=True), (k, key)
    assert s[1]["estimation_error_final"] < np.load(tmp_path / "k1" / "series.npz")["estimation_error"][0]


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(150)
def test_realtime_composed_agents_exchange_in_memory_and_still_publish(ros_env, rclpy_context, spawn, tmp_path):
    """K = N in realtime: every link is in memory (no agent subscribes to another's state), yet a tool sees
    every drone's /drone_<i>/state at the control rate, and the run flies towards the formation."""
    from bearing_as_msgs.msg import NeighborState
    from rclpy.node import NodeNameNonExistentError

    from bearing_as_agent.ros_transport import qos_realtime
    from ros_bringup_helpers import Observer, wait_for_text

    out = tmp_path / "rt"
    p = spawn(bringup_cmd(out, "--n", N, "--graph", "cycle", "--method", "clf", "--mode", "realtime", "--duration",
                          8, "--seed", 0, "--agents-per-process", N), env=ros_env, name="rt")
    assert wait_for_text(p, "discovery done", 60), p.stderr_text()
    obs = Observer(rclpy_context)
    try:
        steps = {i: set() for i in range(N)}
        for i in range(N):
            obs.node.create_subscription(NeighborState, f"/drone_{i}/state",
                                         lambda m, i=i: steps[i].add(int(m.step)), qos_realtime())
        # a fresh participant learns the agents' nodes and their readers from discovery: wait until every node
        # and the readers of the first are known (the process's batch of measurements, realtime: batching.py;
        # the others read nothing here), then no state reader may be among them
        def subs_of(i):
            try:
                return {t for t, _ in obs.node.get_subscriber_names_and_types_by_node("agent", f"/drone_{i}")}
            except NodeNameNonExistentError:
                return set()

        def known():
            return set(obs.node.get_node_names_and_namespaces()) >= {("agent", f"/drone_{i}") for i in range(N)}

        assert obs.until(lambda _v: known() and f"/agents/drones_0_to_{N - 1}/measurements" in subs_of(0), 30), \
            {i: subs_of(i) for i in range(N)}
        for i in range(N):   # the agents' own subscriptions: no state topic
            subs = subs_of(i)
            assert not any(t.endswith("/state") for t in subs), (i, subs)
        assert obs.until(lambda _v: all(len(s) >= 50 for s in steps.values()), 40), {i: len(s) for i, s in steps.items()}
    finally:
        obs.close()
    assert p.wait(timeout=60) == 0, p.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 400 and s["rejected_messages"] == 0
    assert s["formation_error_final"] < np.load(out / "series.npz")["formation_error"][0]
    log = (out / "logs" / f"drones_0-{N - 1}.log").read_text()
    assert f"drone 0: neighbours [1, {N - 1}] (in memory: [1, {N - 1}])" in log
