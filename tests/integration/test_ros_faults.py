"""Faults: an agent process dies mid-run (noticed within 2 s by the simulator, drone named, everything
stopped, results flushed, exit non-zero), the bringup is SIGKILLed (its children still die: parent-death
signal), bad parameters (one line, exit 2, before any process starts)."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from ros_bringup_helpers import (alive, bringup_cmd, read_json, shm_snapshot, stale_shm, wait_for_sim_step,
                                 wait_for_text, wait_gone)

DETECT_S = 2.0


@pytest.mark.ros
@pytest.mark.timeout(120)
# the realtime case waits for its silence timeout on the wall clock: `make test-slow`
@pytest.mark.parametrize("mode", ["lockstep", pytest.param("realtime", marks=pytest.mark.slow)])
def test_agent_death_is_detected_and_named(mode, ros_env, rclpy_context, spawn, tmp_path):
    out = tmp_path / "run"
    shm_before = shm_snapshot()
    bringup = spawn(bringup_cmd(out, "--n", 4, "--mode", mode, "--duration", 600), env=ros_env,
                    name="bringup")
    assert wait_for_text(bringup, "discovery done", 60), bringup.stderr_text()
    procs = read_json(out / "processes.json")
    assert wait_for_sim_step(rclpy_context, 50, 30) >= 50, "the run did not get going"
    os.kill(procs["drone_2"], signal.SIGKILL)
    t_kill = time.monotonic()
    rc = bringup.wait(timeout=30)
    elapsed = time.monotonic() - t_kill
    assert rc == 1, bringup.stderr_text()
    err = bringup.stderr_text()
    assert "drone(s) 2 " in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "agent_dead" and "drone(s) 2 " in s["error"]
    assert s["steps"] > 0 and s["lambda4_final"] is not None  # results so far
    assert (out / "series.npz").exists() and (out / "logs" / "sim.log").exists()
    # noticed within 2 s: the simulator reports how long it had not heard from the drone when it gave up
    # (the agent died after its last message, so this bounds the detection delay); from outside we bound
    # the whole stop (detection + orderly shutdown of the other processes + summary)
    assert s["fault"]["drones"] == [2] and s["fault"]["silent_s"] < DETECT_S, s["fault"]
    assert elapsed < DETECT_S + 8.0, elapsed
    assert wait_gone([v for k, v in procs.items() if k not in ("bringup", "pgid")], 5) == []
    # the SIGKILLed agent's shared memory was cleaned up by the bringup
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_death_of_a_composed_process_names_all_its_drones(ros_env, rclpy_context, spawn, tmp_path):
    """--agents-per-process 3 at N = 5: processes {0, 1, 2} and {3, 4}; SIGKILL of the first is all three."""
    out = tmp_path / "run"
    shm_before = shm_snapshot()
    bringup = spawn(bringup_cmd(out, "--n", 5, "--mode", "lockstep", "--duration", 600,
                                "--agents-per-process", 3), env=ros_env, name="bringup")
    assert wait_for_text(bringup, "discovery done", 60), bringup.stderr_text()
    procs = read_json(out / "processes.json")
    assert procs["drone_0"] == procs["drone_1"] == procs["drone_2"] == procs["drones_0-2"] != procs["drone_3"]
    assert wait_for_sim_step(rclpy_context, 30, 30) >= 30, "the run did not get going"
    os.kill(procs["drones_0-2"], signal.SIGKILL)
    assert bringup.wait(timeout=30) == 1, bringup.stderr_text()
    err = bringup.stderr_text()
    assert "drone(s) 0, 1, 2 " in err, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "agent_dead" and s["fault"]["drones"] == [0, 1, 2], s["fault"]
    assert s["fault"]["silent_s"] < DETECT_S
    assert [a["exit_code"] for a in s["agents"]][:3] == [-signal.SIGKILL] * 3
    assert wait_gone([v for k, v in procs.items() if k not in ("bringup", "pgid")], 5) == []
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []


@pytest.mark.ros
@pytest.mark.timeout(90)
def test_sigkill_of_bringup_takes_children_along(ros_env, spawn, tmp_path):
    out = tmp_path / "run"
    shm_before = shm_snapshot()
    bringup = spawn(bringup_cmd(out, "--n", 3, "--mode", "realtime", "--duration", 600), env=ros_env,
                    name="bringup")
    assert wait_for_text(bringup, "discovery done", 60), bringup.stderr_text()
    procs = read_json(out / "processes.json")
    children = [v for k, v in procs.items() if k not in ("bringup", "pgid")]
    assert all(alive(p) for p in children)
    bringup.send_signal(signal.SIGKILL)
    bringup.wait(timeout=10)
    assert wait_gone(children, 10) == [], "children survived the bringup's SIGKILL"
    # the parent-death signal is SIGTERM: the children shut down cleanly and free their shared memory
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []


@pytest.mark.ros
@pytest.mark.timeout(90)
def test_sigint_of_bringup_exits_130_and_stops_everything(ros_env, rclpy_context, spawn, tmp_path):
    out = tmp_path / "run"
    shm_before = shm_snapshot()
    bringup = spawn(bringup_cmd(out, "--n", 3, "--mode", "realtime", "--duration", 600), env=ros_env,
                    name="bringup")
    assert wait_for_text(bringup, "discovery done", 60), bringup.stderr_text()
    procs = read_json(out / "processes.json")
    assert wait_for_sim_step(rclpy_context, 10, 30) >= 10, "the run did not get going"
    bringup.send_signal(signal.SIGINT)
    assert bringup.wait(timeout=30) == 130, bringup.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["exit_code"] == 130 and s["steps"] > 0
    assert wait_gone([v for k, v in procs.items() if k not in ("bringup", "pgid")], 5) == []
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []


def run_bringup(args, env, tmp_path):
    return subprocess.run([sys.executable, "-m", "bearing_as_sim.bringup", "--out", str(tmp_path / "o"),
                           *args], env=env, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("args, words", [
    (["--k", "-1"], "k must be"),
    (["--agents-per-process", "0"], "agents-per-process"),
    (["--n", "1"], "n must be"),
    (["--graph", "star"], "unknown graph"),
    (["--edges", "0-1,1-9", "--n", "4"], "9"),
    (["--rate", "0"], "rate"),
    (["--rounds", "0"], "rounds"),
    (["--mode", "fast"], "invalid choice"),
    (["--domain-id", "999"], "domain-id"),
    (["--params", "/nonexistent.yaml"], "cannot read"),
])
def test_bad_params_exit_2_before_any_process(args, words, tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID="0")
    r = run_bringup(args, env, tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()  # nothing started, nothing written


def test_bad_ros_yaml_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    k_e: [1, 2\n")
    r = run_bringup(["--params", str(bad)], dict(os.environ), tmp_path)
    assert r.returncode == 2 and "not valid YAML" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("/**:\n  ros__parameters:\n    warp_speed: 9\n")
    r = run_bringup(["--params", str(unknown)], dict(os.environ), tmp_path)
    assert r.returncode == 2 and "warp_speed" in r.stderr
