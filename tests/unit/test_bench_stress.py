"""The stress suite's bookkeeping (ROS-free): the processes of a run are found by their environment marker,
an orphan's exit status is kept, and the report counts what it must."""
from __future__ import annotations

import os
import random
import subprocess
import sys
import time

from bearing_as_sim.bench import stress


def test_marked_processes_are_found_and_only_they():
    token = f"test-{os.getpid()}-{time.monotonic_ns()}"
    env = dict(os.environ, **{stress.MARKER: token})
    mine = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"], env=env)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        end = time.monotonic() + 10
        while mine.pid not in stress.marked_pids(token) and time.monotonic() < end:
            time.sleep(0.02)
        found = stress.marked_pids(token)
        assert mine.pid in found and other.pid not in found
        mine.kill()
        mine.wait()
        assert mine.pid not in stress.marked_pids(token)  # gone (reaped) is gone
    finally:
        for p in (mine, other):
            p.kill()
            p.wait()


def test_roles_name_the_ros_processes():
    assert stress.role("python -m bearing_as_agent.agent_group --ids 0,1") == "agent_group"
    assert stress.role("python -m bearing_as_agent.agent_node --ros-args") == "agent"
    assert stress.role("python -m bearing_as_sim.sim_node --ros-args") == "sim"
    assert stress.role("python -m bearing_as_sim.bringup --n 3") == "bringup"
    assert stress.role("git rev-parse HEAD") == "helper"


def test_plan_covers_every_way_phase_and_k():
    rng = random.Random(0)
    cycles = [stress.plan(rng, i, stress.KINDS) for i in range(200)]
    assert {c.kind for c in cycles} == set(stress.KINDS)
    assert {c.phase_aimed for c in cycles} == set(stress.PHASES)
    assert {c.mode for c in cycles} == {"lockstep", "realtime"}
    assert {c.k for c in cycles} >= {1, 2, 4} and all(c.k <= c.n for c in cycles)


def test_report_counts_leftovers_and_slowest_exit():
    a = stress.Cycle(index=0, kind="kill", phase_aimed="drain", mode="lockstep", k=1, n=3, phase="drain",
                     exits={"agent 11": 0.4, "sim 10": 1.5}, codes={"agent 11": 0, "sim 10": 0})
    b = stress.Cycle(index=1, kind="sigint", phase_aimed="running", mode="realtime", k=2, n=4, phase="running",
                     exits={"agent_group 21": 15.2}, codes={"agent_group 21": -9}, left=["agent_group 21"],
                     stuck=["agent_group 21"])
    rep = stress.report([a, b], "/tmp/x", 10.0, True)
    assert rep["cycles"] == 2 and rep["left_behind"] == 1 and rep["slow_processes"] == 1
    assert rep["slowest_exit_s"] == 15.2 and rep["slowest_cycle"] == 1
    assert rep["kinds"] == {"kill": 1, "sigint": 1}
    assert rep["exit_codes"] == {"agent:0": 1, "sim:0": 1, "agent_group:-9": 1}


def test_bad_kinds_are_one_line_errors(capsys):
    assert stress.main(["--kinds", "sigfoo", "--cycles", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --kinds") and err.count("\n") == 1


def test_an_out_folder_with_an_earlier_run_is_refused_in_one_line(tmp_path, capsys):
    from bearing_as_sim.bench import stress

    (tmp_path / "cycle-0000").mkdir()
    assert stress.main(["--cycles", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds a stress run" in err
