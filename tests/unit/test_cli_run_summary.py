"""The bringup's summary.json: status and exit code, agent entries, strict JSON, and the log tail."""
from __future__ import annotations

import json
import os
import signal
from types import SimpleNamespace

import numpy as np

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.config import DistParams
from bearing_as_sim.cli import run_summary
from bearing_as_sim.cli.log_tail import LogTail

OPTS = dict(method="as", mode="lockstep", transport="dds", rate=100.0, domain_id=3)


def test_outcome():
    done = {"status": "completed", "error": ""}
    assert run_summary.outcome(done, 0, None) == ("completed", "", 0)
    assert run_summary.outcome(done, 1, None) == ("completed", "", 1)  # the simulator exited with an error
    assert run_summary.outcome({}, None, None) == ("no_result", run_summary.NO_RESULT, 1)
    assert run_summary.outcome(done, 0, None, "drone_2 exited") == ("agent_dead", "drone_2 exited", 1)
    assert run_summary.outcome(done, 0, signal.SIGINT, "drone_2 exited") == ("interrupted", "", 130)
    assert run_summary.outcome(done, 0, signal.SIGTERM)[2] == 143


def test_agent_entries():
    graph = make_graph("line", 3)
    procs = {f"drone_{i}": SimpleNamespace(pid=100 + i, returncode=0) for i in range(3)}
    start = {"_t": 10.0, "drone_0": 1.0, "drone_1": 1.0}
    end = {"_t": 12.0, "drone_0": 2.0, "drone_1": 1.5}
    res = {"rejected_by_drone": [0, 4, 0], "missed_by_drone": [1], "odometry_missing_by_drone": [0, 0, 2]}
    a = run_summary.agent_entries(graph, procs, ["drone_2"], res, start, end)
    assert [e["cpu_fraction"] for e in a] == [0.5, 0.25, None]  # drone_2 never sampled
    assert [e["killed"] for e in a] == [False, False, True]
    assert a[1]["rejected_messages"] == 4 and a[1]["missed_deadlines"] is None
    assert [e["odometry_missing"] for e in a] == [0, 0, 2]
    assert a[1]["neighbors"] == [0, 2] and a[2]["log"] == os.path.join("logs", "drone_2.log")
    assert all(e["cpu_fraction"] is None for e in run_summary.agent_entries(graph, procs, [], res, {}, end))


def test_summary_written_as_strict_json(tmp_path):
    params, graph, dist = Params(duration=1.0), make_graph("cycle", 7), DistParams()
    res = {"steps": 100, "lambda4_final": np.float64(0.5), "latency_ms": {"p50": float("nan")}}
    s = run_summary.summary(params, graph, dist, OPTS, res, "completed", "", 1.0, [], 0)
    assert s["files"] == run_summary.FILES and s["files"] is not run_summary.FILES
    assert s["steps_planned"] == 100 and s["rounds"] == dist.rounds and s["provenance"]["domain_id"] == 3
    path = run_summary.write(str(tmp_path), s)
    back = json.loads(open(path).read())
    assert back["lambda4_final"] == 0.5 and back["latency_ms"] == {"p50": None} and back["peak_speed"] is None
    assert os.listdir(tmp_path) == ["summary.json"]
    assert "status completed, 100 steps, lambda4 0.5" in run_summary.result_line(path, s)


def test_log_tail_gives_complete_lines_only(tmp_path):
    path = tmp_path / "sim.log"
    tail = LogTail(str(path))
    assert tail.lines() == []  # not written yet
    path.write_bytes(b"one\ntw")
    assert tail.lines() == ["one"]
    with open(path, "ab") as fh:
        fh.write(b"o\nthree\n")
    assert tail.lines() == ["two", "three"] and tail.lines() == []


def test_a_dead_composed_process_is_all_of_its_drones():
    """The simulator named drone 2 (0 and 1 had answered the step before their shared process died)."""
    res = {"status": "agent_dead", "error": "drone(s) 2 did not answer step 141 within 1.5 s (agent dead?)",
           "fault": {"drones": [2], "silent_s": 1.6}}
    out = run_summary.with_dead_processes(res, [0, 1, 2])
    assert out["fault"] == {"drones": [0, 1, 2], "silent_s": 1.6}
    assert out["error"].startswith("drone(s) 0, 1, 2 did not answer step 141") and "process exited" in out["error"]
    assert res["fault"]["drones"] == [2]                      # the input is left as it was
    assert run_summary.with_dead_processes(res, [2]) is res   # nothing to add
    assert run_summary.with_dead_processes(res, []) is res
    done = {"status": "completed", "error": ""}
    assert run_summary.with_dead_processes(done, [0]) is done


def test_a_live_neighbour_that_waited_for_the_dead_one_is_not_named_dead():
    """Lockstep: drone 3 waited for dead drone 2's state and did not answer either; only 2's process exited."""
    res = {"status": "agent_dead", "error": "drone(s) 2, 3 did not answer step 54 within 1.5 s (agent dead?)",
           "fault": {"drones": [2, 3], "silent_s": 1.5}}
    out = run_summary.with_dead_processes(res, [2])
    assert out["fault"] == {"drones": [2], "silent_s": 1.5}
    assert out["error"].startswith("drone(s) 2 did not answer step 54") and "3, alive, waited" in out["error"]
    assert run_summary.with_dead_processes(res, []) is res    # no process known dead: the simulator's word


def test_result_line_gives_the_task_own_formation_error():
    from bearing_as_sim.cli.run_summary import result_line
    s = {"status": "completed", "steps": 10, "lambda4_final": 1.0, "estimation_error_final": 0.1,
         "formation_error_final": 2.2, "formation_error_yawfree_final": 0.14, "min_distance": 0.31}
    assert "formation error 2.2," in result_line("x", {**s, "params": {"formation_task": "oriented"}})
    line = result_line("x", {**s, "params": {"formation_task": "yaw-free"}})
    assert "formation error (yaw-free) 0.14," in line and "2.2" not in line
