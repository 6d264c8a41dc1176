"""Realtime mode: a wall-clock run of N = 7 drones at 50 Hz reaches the formation, and reports its missed
deadlines and message latency. The launch file (apt users) is checked where `launch` is installed."""
import importlib.util
import json
from pathlib import Path

import pytest

from ros_bringup_helpers import bringup_cmd

ROOT = Path(__file__).resolve().parents[2]

# Threshold: after 12 s the formation error (true positions, translation removed) is below 20% of its
# initial value and below 0.6 m. On the 1-redundantly rigid graph with the CLF-QP controller the
# in-process run (same seed, dt = 0.02) is at 0.21 m at t = 10 s from 3.07 m at t = 0; AS on the same
# graph oscillates more (it trades formation for information), so its error is not monotone in 10 s.
RATIO = 0.2
ABS_M = 0.6


# slow: a 12 s wall-clock run of 8 processes (make test keeps the 2 s realtime runs of test_ros_formation_tasks)
@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(120)
def test_realtime_n7_reaches_formation(ros_env, spawn, tmp_path):
    out = tmp_path / "rt"
    p = spawn(bringup_cmd(out, "--n", 7, "--graph", "rbr", "--method", "clf", "--mode", "realtime",
                          "--duration", 12, "--seed", 0), env=ros_env, name="bringup")
    assert p.wait(timeout=100) == 0, p.stderr_text()
    s = json.loads((out / "summary.json").read_text())
    import numpy as np

    series = np.load(out / "series.npz")
    e0 = float(series["formation_error"][0])
    assert s["mode"] == "realtime" and s["steps"] == 600 and s["rate_hz"] == 50
    assert s["formation_error_final"] < RATIO * e0 and s["formation_error_final"] < ABS_M, (e0, s)
    assert s["estimation_error_final"] < float(series["estimation_error"][0])
    # the realtime bookkeeping is there and plausible (values depend on the machine's load)
    assert s["latency_ms"]["count"] > 0.5 * 7 * 600 and s["latency_ms"]["p50"] < 20.0
    assert 0 <= s["missed_deadlines"] <= 7 * 600
    assert s["rejected_messages"] == 0
    assert all(a["cpu_fraction"] is not None and 0 < a["cpu_fraction"] < 1 for a in s["agents"])


# `launch` alone is not enough: the launch/ folder of bearing_as_sim on the path is a namespace package of that name
@pytest.mark.skipif(importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None,
                    reason="ROS 2 launch / launch_ros not installed (apt only; not on PyPI)")
def test_launch_file_starts_the_bringups_processes(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "bringup_launch", ROOT / "ros_ws/src/bearing_as_sim/launch/bringup.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from launch import LaunchContext

    ld = mod.generate_launch_description()
    ctx = LaunchContext()
    ctx.launch_configurations.update(out_dir=str(tmp_path), agents_per_process="3")
    opaque = [a for a in ld.entities if type(a).__name__ == "OpaqueFunction"][0]
    processes = opaque.execute(ctx)
    assert len(processes) == 1 + 3  # the simulator and drones 0-2, 3-5, 6
    assert (tmp_path / "params.yaml").is_file()
