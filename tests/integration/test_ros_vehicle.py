"""The bringup flying a vehicle with dynamics over ROS (docs/ros.md, "A real vehicle"): RotorPy Crazyflies in the
simulator node, the agents' observers integrating the odometry it publishes on /drone_<i>/odom.

- fast: 3 drones, 0.5 s, lockstep, recorded: the run completes, the estimation error falls, no pair comes
  closer than d_safe - 0.02 m, it equals the in-process transport, and the bag holds every drone's odometry
  at every step (the pose at T is the simulator's final position; the velocity is the quadrotor's, not the
  command it was given), and what was flown stays bounded (peak speed and acceleration, altitude, a
  formation error never above its initial value);
- slow: 7 drones on a cycle for 20 s (the same checks but the bag, and the formation error at T);
- bad input: one line and exit 2 (RotorPy missing: the line says what to install; tau, a_max not positive).
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from ros_bringup_helpers import bringup_cmd

D_SAFE = 0.3           # Params' default d_safe [m]
MISMATCH = 0.02        # what the lag model the filter assumes may miss of RotorPy's quadrotor [m]
TOL = 1e-9
# The formation stays bounded: without the fleet's tilt and set-point limits (core/rotorpy_vehicle.py) the
# 7-drone run flipped a drone at 11 s and ended with 38 m/s commanded, 16 m/s and 22 m/s^2 flown, a formation
# error of 21 m and a drone at z = -45 m; with them and the vehicle's filter: 2.2 m/s and 8.7 m/s^2 flown, a
# formation error of 1.18 m.
FLOWN_SPEED_MAX = 4.0            # [m/s]
ACCEL_MAX = 12.0                 # [m/s^2]: the limits allow a demand of |a| <= 9.8 m/s^2
Z_RANGE = (-1.0, 5.0)            # altitude at T [m]: the drones start in [0, 4] m, the formation is at z = 0
FORMATION_ERROR_FINAL_MAX = 2.0  # [m] at 20 s (it starts at 3.07 m; the lag model ends at 1.50 m)


def xyz(v):
    return [v.x, v.y, v.z]


def check_run(out, steps, separation=True):
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["steps"] == steps, s.get("error")
    assert s["params"]["vehicle"] == "rotorpy"
    series = np.load(out / "series.npz")
    assert s["estimation_error_final"] < series["estimation_error"][0]
    if separation:
        assert s["min_distance"] >= D_SAFE - MISMATCH, s["min_distance"]
    assert s["below_ds_steps"] >= 0
    assert s["flown_speed_peak"] <= FLOWN_SPEED_MAX, s["flown_speed_peak"]
    assert s["accel_peak"] <= ACCEL_MAX, s["accel_peak"]
    z = np.asarray(s["p_final"])[:, 2]
    assert Z_RANGE[0] <= z.min() and z.max() <= Z_RANGE[1], z
    fe = series["formation_error"]
    assert np.all(np.isfinite(fe)) and fe.max() <= fe[0], fe      # never further from the formation than at t = 0
    return s


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_rotorpy_lockstep_bringup_records_odometry(ros_env, spawn, tmp_path):
    pytest.importorskip("rotorpy")
    pytest.importorskip("rosbags")
    args = ["--n", 3, "--graph", "cycle", "--mode", "lockstep", "--duration", 0.5, "--seed", 1,
            "--vehicle", "rotorpy"]
    dds = spawn(bringup_cmd(tmp_path / "dds", *args, "--record"), env=ros_env, name="dds")
    inproc = spawn(bringup_cmd(tmp_path / "inproc", *args, "--transport", "inproc"), env=ros_env, name="inproc")
    assert inproc.wait(timeout=90) == 0, inproc.stderr_text()
    assert dds.wait(timeout=150) == 0, dds.stderr_text()
    a = check_run(tmp_path / "dds", 50)
    b = json.loads((tmp_path / "inproc" / "summary.json").read_text())
    for key in ("estimation_error_final", "formation_error_final", "lambda4_final", "min_distance"):
        assert abs(a[key] - b[key]) <= TOL * max(1.0, abs(b[key])), (key, a[key], b[key])
    assert a["below_ds_steps"] == b["below_ds_steps"]

    rec = a["record"]
    for i in range(3):
        assert rec[f"/drone_{i}/odom"]["published"] == rec[f"/drone_{i}/odom"]["recorded"] == 51
    from bearing_as_sim.cli.bag import read_bag

    topics = [f"/drone_{i}/{leaf}" for i in range(3) for leaf in ("odom", "cmd_vel")]
    data = read_bag(str(tmp_path / "dds" / "bag"), topics)

    def by_stamp(msgs):
        return sorted((m for _, m in msgs), key=lambda m: m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)

    flew_other_than_told = 0.0
    for i in range(3):
        odom, cmd = by_stamp(data[f"/drone_{i}/odom"]), by_stamp(data[f"/drone_{i}/cmd_vel"])
        assert len(odom) == len(cmd) == 51
        assert all(o.header.frame_id == "world" and o.child_frame_id == f"drone_{i}" for o in odom)
        assert xyz(odom[0].twist.twist.linear) == [0.0, 0.0, 0.0]      # at rest at t = 0
        np.testing.assert_array_equal(xyz(odom[-1].pose.pose.position), a["p_final"][i])
        q = odom[-1].pose.pose.orientation
        assert abs(q.x) == abs(q.y) == 0.0 and abs(q.z ** 2 + q.w ** 2 - 1.0) < 1e-12
        v = np.array([xyz(o.twist.twist.linear) for o in odom[1:]])
        u = np.array([xyz(c.twist.linear) for c in cmd[:-1]])
        flew_other_than_told = max(flew_other_than_told, float(np.max(np.abs(v - u))))
    assert flew_other_than_told > 1e-3     # the quadrotor's velocity is measured, not its command echoed


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)
def test_rotorpy_seven_drones_cycle_20s(ros_env, spawn, tmp_path):
    pytest.importorskip("rotorpy")
    p = spawn(bringup_cmd(tmp_path / "run", "--n", 7, "--graph", "cycle", "--mode", "lockstep", "--duration", 20,
                          "--seed", 0, "--vehicle", "rotorpy", "--step-timeout", 10), env=ros_env, name="rotorpy7")
    assert p.wait(timeout=850) == 0, p.stderr_text()
    # the filter keeps D_s + FILTER_MARGIN under rotorpy: this seed 0.4102 m in process (with a 0.5 m horizontal
    # set-point lead limit: 0.2955 m); a measured margin, not a guarantee (docs/method.md,
    # "Collision avoidance for the lag": in process, seeds 0-6 came to 0.320 m at the least)
    s = check_run(tmp_path / "run", 2000)
    assert s["formation_error_final"] <= FORMATION_ERROR_FINAL_MAX, s["formation_error_final"]
    print(f"rotorpy 7 drones 20 s: estimation error {s['estimation_error_final']:.4g} m, "
          f"min distance {s['min_distance']:.4g} m, below d_safe {s['below_ds_steps']} steps, formation error "
          f"{s['formation_error_final']:.4g} m, peak commanded speed {s['peak_speed']:.4g} m/s, flown "
          f"{s['flown_speed_peak']:.4g} m/s, {s['accel_peak']:.4g} m/s^2")


def run_bringup(args, env, tmp_path):
    return subprocess.run(bringup_cmd(tmp_path / "bad", *args), env=env, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("transport", ["dds", "inproc"])
@pytest.mark.parametrize("flags, words", [
    (["--vehicle-tau", 0], "vehicle_tau"),
    (["--vehicle-tau", "nan"], "vehicle_tau"),
    (["--a-max", -1], "a_max"),
    (["--a-max", "inf"], "a_max"),
    (["--vehicle", "bicycle"], "vehicle"),
])
def test_bad_vehicle_input_is_one_line_exit_2(ros_env, tmp_path, transport, flags, words):
    r = run_bringup(["--n", 3, "--vehicle", "lag", "--transport", transport, *flags], ros_env, tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "bad" / "summary.json").exists()


@pytest.mark.parametrize("transport", ["dds", "inproc"])
def test_rotorpy_missing_says_what_to_install(ros_env, tmp_path, transport):
    hidden = tmp_path / "hide" / "rotorpy"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text("raise ImportError('RotorPy hidden by the test')\n")
    env = dict(ros_env, PYTHONPATH=f"{tmp_path / 'hide'}:{ros_env.get('PYTHONPATH', '')}")
    r = run_bringup(["--n", 3, "--vehicle", "rotorpy", "--transport", transport], env, tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install rotorpy" in lines[0] and "Traceback" not in r.stderr, r.stderr
