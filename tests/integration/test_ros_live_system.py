"""A running ROS system seen from outside: the graph (each agent subscribes only to its own measurements
and its neighbours' state), the inspect tool (list / echo / hz), malformed messages injected by a foreign
node (rejected and counted), then SIGTERM of the bringup (exit 143, results flushed, no orphans, no stale
shared memory)."""
import json
import math
import signal
import subprocess
import sys
import time

import pytest

from bearing_as_agent.distributed.agent import consensus_channels
from bearing_as_agent.distributed.messages import StateLayout

from ros_bringup_helpers import (Observer, bringup_cmd, read_json, shm_snapshot, stale_shm, wait_for_text,
                                 wait_gone)

N = 5
REJECT_WAIT_S = 60.0   # deadline for the simulator to count the injected messages' rejections
LIST_WAIT_S = 30.0     # deadline for `inspect list` to show the system's topics
ALLOWED_EXTRA = {"/clock", "/rosout", "/parameter_events"}


def cycle_neighbors(i, n=N):
    return sorted({(i - 1) % n, (i + 1) % n})


def agent_subscriptions(node, i, timeout=20.0):
    end = time.monotonic() + timeout
    subs = []
    while time.monotonic() < end:
        try:
            subs = node.get_subscriber_names_and_types_by_node("agent", f"/drone_{i}")
        except Exception:  # noqa: BLE001 - node not discovered yet
            subs = []
        if len(subs) >= 2 + len(cycle_neighbors(i)):
            break
        time.sleep(0.2)
    return {t for t, _ in subs}


def inspect(env, *args, timeout=30):
    return subprocess.run([sys.executable, "-m", "bearing_as_sim.inspect", *[str(a) for a in args]], env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_graph_inspect_rejections_and_sigterm(ros_env, rclpy_context, spawn, tmp_path):
    from bearing_as_msgs.msg import Metrics, NeighborState
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    shm_before = shm_snapshot()
    out = tmp_path / "run"
    # realtime: the system keeps running (wall clock) while we look at it
    bringup = spawn(bringup_cmd(out, "--n", N, "--graph", "cycle", "--mode", "realtime", "--duration", 120),
                    env=ros_env, name="bringup")
    assert wait_for_text(bringup, "discovery done", 60), bringup.stdout_text() + bringup.stderr_text()
    procs = read_json(out / "processes.json")

    obs = Observer(rclpy_context)
    node = obs.node
    try:
        # 1. the ROS graph: agent i subscribes to its own topics and its neighbours' state, nothing else
        for i in range(N):
            subs = agent_subscriptions(node, i)
            expected = {f"/drone_{i}/bearings", f"/drone_{i}/proximity", f"/drone_{i}/odom"} | {f"/drone_{j}/state"
                                                                           for j in cycle_neighbors(i)}
            assert expected <= subs, (i, subs)
            assert subs - expected <= ALLOWED_EXTRA, (i, subs - expected)
            pubs = {t for t, _ in node.get_publisher_names_and_types_by_node("agent", f"/drone_{i}")}
            assert {f"/drone_{i}/state", f"/drone_{i}/step_done", f"/drone_{i}/cmd_vel",
                    f"/drone_{i}/estimate"} <= pubs, pubs

        # 2. malformed messages from a foreign node on drone 0's state topic: NaN, wrong consensus size,
        #    a sender id that is not drone 0 (every neighbour of 0 must reject all three)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        pub = node.create_publisher(NeighborState, "/drone_0/state", qos)
        obs.until(lambda _: pub.get_subscription_count() >= len(cycle_neighbors(0)), 10)
        bad = []
        m = NeighborState(sender_id=0, step=10**9, round=1)
        m.p_hat[0] = math.nan
        m.x = [0.0] * StateLayout().x_len                  # the paper's layout: one vector
        m.consensus = [0.0] * consensus_channels(False)   # the oriented task's K
        bad.append(m)
        m = NeighborState(sender_id=0, step=10**9, round=2)
        m.x = [0.0] * StateLayout().x_len
        m.consensus = [0.0] * 3
        bad.append(m)
        m = NeighborState(sender_id=3, step=10**9, round=3)
        m.x = [0.0] * StateLayout().x_len
        m.consensus = [0.0] * consensus_channels(False)   # the oriented task's K
        bad.append(m)
        # Best effort into depth-1 queues: copies get dropped, so keep sending (each copy is rejected again)
        # until the simulator's count -- what summary.json reports -- has them, or the deadline passes.
        obs.watch(Metrics, "/sim/metrics", lambda msg: int(msg.rejected_messages))
        sent = [time.monotonic() - 1.0]

        def send_bad():
            if time.monotonic() - sent[0] >= 0.2:
                sent[0] = time.monotonic()
                for msg in bad:
                    pub.publish(msg)

        obs.until(lambda v: v.get("/sim/metrics", 0) >= 2 * 3, REJECT_WAIT_S, each=send_bad)
        seen = dict(obs.values)
    finally:
        obs.close()
        # this process's participant (one per context) sent to the run's drones over shared memory, so it has
        # their ports open: close it now, before the run's processes exit and remove their ports, so that the
        # stale-memory check at the end sees what the run left, not what this test still held
        rclpy_context.try_shutdown()

    # 3. inspect: list, echo, hz on the running system (honours --domain-id)
    dom = ros_env["ROS_DOMAIN_ID"]
    # a fresh process discovers a dozen participants; on a loaded machine that can outlast list's own wait,
    # so ask again until both topics are listed or the deadline passes
    wanted = ("/drone_0/bearings [bearing_as_msgs/msg/Bearings]", "/sim/metrics [bearing_as_msgs/msg/Metrics]")
    deadline = time.monotonic() + LIST_WAIT_S
    while True:
        r = inspect(ros_env, "--domain-id", dom, "list", "-t")
        assert r.returncode == 0, r.stderr
        if all(w in r.stdout for w in wanted) or time.monotonic() > deadline:
            break
    assert all(w in r.stdout for w in wanted), r.stdout
    r = inspect(ros_env, "--domain-id", dom, "echo", "/sim/metrics", "-n", "1", "--json")
    assert r.returncode == 0, r.stderr
    metrics = json.loads(r.stdout.strip().splitlines()[0])
    assert metrics["lambda4"] > 0 and metrics["header"]["frame_id"] == "world"
    r = inspect(ros_env, "--domain-id", dom, "hz", "/drone_0/bearings", "--duration", 3)
    assert r.returncode == 0, r.stderr
    rates = [float(line.split()[-1]) for line in r.stdout.splitlines() if line.startswith("average rate")]
    # what `inspect hz` reports is checked against the rate the simulator published at (its steps per second,
    # from the summary below), not against the nominal 50 Hz: on a loaded machine a realtime run falls behind,
    # and the tool must say so rather than match a constant
    assert rates, r.stdout
    r = inspect(ros_env, "--domain-id", dom, "echo", "/no/such/topic", "--wait", "1")
    assert r.returncode == 2 and "not found" in r.stderr

    # 4. SIGTERM: exit 143, results so far written, every process gone, no stale shared memory
    bringup.send_signal(signal.SIGTERM)
    assert bringup.wait(timeout=30) == 143, bringup.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["exit_code"] == 143
    assert s["steps"] > 50
    assert 0.5 * s["steps_per_s"] < rates[-1] < min(70.0, 1.5 * s["steps_per_s"]), (rates, s["steps_per_s"])
    assert s["rejected_messages"] >= 2 * 3, (s["agents"], seen)
    assert {a["id"] for a in s["agents"] if a["rejected_messages"]} <= set(cycle_neighbors(0))
    assert wait_gone([procs[k] for k in procs if k not in ("bringup", "pgid")], 5) == []
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []
