"""Realtime with composed processes: each process takes its drones' measurements in one StepBatch per step
and answers in one (batching.py), and the per-drone topics that only tools read go out while someone reads
them (demand.py): a subscriber that appears mid-run starts getting a drone's cmd_vel (an agent's topic) and
its bearings (the simulator's per-drone copy of a batched drone), and the run answers its steps."""
import json

import pytest

from ros_bringup_helpers import Observer, bringup_cmd, wait_for_text

N, K = 4, 2


@pytest.mark.ros
@pytest.mark.timeout(90)
def test_batched_realtime_run_serves_late_subscribers(ros_env, rclpy_context, spawn, tmp_path):
    from bearing_as_msgs.msg import Bearings
    from geometry_msgs.msg import TwistStamped
    from rclpy.node import NodeNameNonExistentError

    out = tmp_path / "rt"
    p = spawn(bringup_cmd(out, "--n", N, "--graph", "cycle", "--method", "clf", "--mode", "realtime", "--duration",
                          4, "--seed", 0, "--agents-per-process", K), env=ros_env, name="rt")
    assert wait_for_text(p, "discovery done", 60), p.stderr_text()
    obs = Observer(rclpy_context)
    try:
        def subs_of(i):
            try:
                return {t for t, _ in obs.node.get_subscriber_names_and_types_by_node("agent", f"/drone_{i}")}
            except NodeNameNonExistentError:
                return set()

        # the first node of each process carries its batch subscription; no agent reads its own topics
        assert obs.until(lambda _v: "/agents/drones_0_to_1/measurements" in subs_of(0)
                         and "/agents/drones_2_to_3/measurements" in subs_of(2), 30), (subs_of(0), subs_of(2))
        for i in range(N):
            assert not subs_of(i) & {f"/drone_{i}/bearings", f"/drone_{i}/proximity", f"/drone_{i}/odom"}, subs_of(i)
        got = {"cmd": set(), "bearings": set()}
        obs.node.create_subscription(TwistStamped, "/drone_1/cmd_vel",
                                     lambda m: got["cmd"].add(m.header.stamp.nanosec + 10**9 * m.header.stamp.sec),
                                     _best_effort())
        obs.node.create_subscription(Bearings, "/drone_2/bearings", lambda m: got["bearings"].add(int(m.step)),
                                     _best_effort())
        assert obs.until(lambda _v: len(got["cmd"]) >= 10 and len(got["bearings"]) >= 10, 30), \
            {k: len(v) for k, v in got.items()}
    finally:
        obs.close()
    assert p.wait(timeout=60) == 0, p.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed", s["status"]
    steps = s["steps"]
    sim = json.loads((out / "sim_result.json").read_text())["published"]
    # one batch per step and process; the per-drone copies only while the test read them
    assert sim["/agents/drones_0_to_1/measurements"] == sim["/agents/drones_2_to_3/measurements"] == steps + 1
    assert 10 <= sim.get("/drone_2/bearings", 0) < steps
    assert sim.get("/drone_0/bearings", 0) == 0
    # the simulator used the batched answers: the drones' commands moved the formation
    assert s["missed_deadlines"] < N * steps
    logs = "".join(f.read_text() for f in (out / "logs").glob("drones_*.log"))
    assert logs.count("batched on") == N and "batches " in logs


def _best_effort():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
