"""The formation tasks and the robustness options over ROS: a realtime run (wall clock, one round per step) of
the yaw-free task with --u-max and --bearing-noise completes with the limit kept and the values in every
node's parameters; a drone started with the yaw-free task and a rotation rate exits 2 with one line.
(Lockstep equality with the in-process backend in every task: test_ros_lockstep.py.)"""
import json
import subprocess
import sys

import pytest
import yaml

from ros_bringup_helpers import bringup_cmd

U_MAX = 0.5


@pytest.mark.ros
@pytest.mark.slow   # a wall-clock run; the lockstep runs check the same options in `make test`
@pytest.mark.timeout(90)
def test_realtime_yaw_free_honours_u_max_and_noise(ros_env, spawn, tmp_path):
    out = tmp_path / "rt"
    p = spawn(bringup_cmd(out, "--n", 5, "--graph", "cycle", "--mode", "realtime", "--duration", 2, "--seed", 2,
                          "--formation-task", "yaw-free", "--u-max", U_MAX, "--bearing-noise", 0.01),
              env=ros_env, name="bringup")
    assert p.wait(timeout=80) == 0, p.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["mode"] == "realtime" and s["steps"] == 100
    shared = yaml.safe_load((out / "params.yaml").read_text())["/**"]["ros__parameters"]
    for key, value in (("formation_task", "yaw-free"), ("u_max", U_MAX), ("bearing_noise", 0.01)):
        assert s["params"][key] == value and shared[key] == value, key
    # the in-process run of this seed without the limit exceeds it (1.84 m/s measured): the limit acts. The
    # CBF (after the limit) could add to the speed on steps it acts; in-process it acts on none in this seed,
    # with or without the limit.
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.distributed import simulate

    ref = simulate(make_graph("cycle", 5), Params.from_mapping(s["params"]).replace(u_max=0.0), [2], "as")
    assert ref["peak_speed"][0] > U_MAX >= s["peak_speed"] - 1e-9


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_agent_node_refuses_yaw_free_with_a_rotation_rate(ros_env):
    # The nodes fly the default formation (there is no formation parameter): the vertical-line refusal of the
    # yaw-free task is core.formation's (tests/unit/test_core_formation.py). What a node refuses itself is an
    # invalid Params: yaw-free with W != 0 exits 2 with one line.
    cmd = [sys.executable, "-m", "bearing_as_agent.agent_node", "--ros-args", "-p", "id:=0", "-p", "n:=4",
           "-p", "graph:=cycle", "-p", "formation_task:=yaw-free", "-p", "rotation_rate:=0.1"]
    p = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=50)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "rotation" in lines[0] and "Traceback" not in p.stderr
