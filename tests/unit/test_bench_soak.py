"""bench soak: the report of one long realtime run (RSS and CPU from the process samples, the verdict line),
bad input, and -- in make test-slow -- the whole plumbing on a run of seconds."""
import json
import subprocess
import sys

import pytest

from bearing_as_sim.bench import soak

# samples as bench.scale.proc_sampler takes them: (time, {name: (pid, CPU s, RSS MB)}); drones 0-1 share pid 11
FIRST = (100.0, {"sim": (10, 5.0, 80.0), "drone_0": (11, 2.0, 60.0), "drone_1": (11, 2.0, 60.0),
                 "drones_0-1": (11, 2.0, 60.0), "drone_2": (12, 1.0, 50.0)})
LAST = (200.0, {"sim": (10, 35.0, 90.0), "drone_0": (11, 8.0, 61.0), "drone_1": (11, 8.0, 61.0),
                "drones_0-1": (11, 8.0, 61.0), "drone_2": (12, 4.0, 50.5)})


def summary(rate, status="completed"):
    return {"n": 3, "status": status, "steps": 5000, "wall_time_s": 100.0, "missed_deadline_rate": rate,
            "latency_ms": {"p50": 1.5, "p99": 9.0, "max": 30.0, "mean": 2.0}, "sim_overruns": 0,
            "agents": [{"pid": 11}, {"pid": 11}, {"pid": 12}]}


def test_report_counts_each_process_once():
    rep = soak.soak_report(summary(0.002), FIRST, LAST, 0.5, 0.7)
    assert rep["rss_mb"] == {"agents_start": 110.0, "agents_end": 111.5, "sim_start": 80.0, "sim_end": 90.0}
    assert rep["cpu_per_agent"] == pytest.approx((6.0 + 3.0) / 100.0 / 3)    # two processes, three drones
    assert rep["sim_cpu"] == pytest.approx(0.3)
    assert rep["agent_processes"] == 2 and rep["latency_ms"] == {"p50": 1.5, "p99": 9.0, "max": 30.0}
    line = soak.verdict_line(rep, 2)
    assert line.startswith("soak N=3 K=2 100 s: missed 0.20 %, latency p50 1.5 / p99 9.0 / max 30.0 ms")
    assert "RSS agents 110 -> 112 MB, simulator 80 -> 90 MB" in line and line.endswith("-> holds (< 1 % missed: met)")


def test_verdict_misses_and_load():
    assert soak.verdict_line(soak.soak_report(summary(0.05), FIRST, LAST, 0.5, 0.5), 2).endswith(
        "does not hold (< 1 % missed: missed)")
    assert soak.verdict_line(soak.soak_report(summary(0.0, "agent_dead"), FIRST, LAST, 0.5, 0.5), 2).endswith(
        "does not hold (< 1 % missed: missed)")
    loaded = soak.verdict_line(soak.soak_report(summary(0.0), FIRST, LAST, 6.2, 6.0), 2)
    assert loaded.endswith("-> holds (< 1 % missed: not judged (load average 6.20 at the start, above 2))")
    # a run that never started: no samples, no figures, still one line
    rep = soak.soak_report({"n": 3, "status": "discovery_failed"}, None, None, 0.5, 0.5)
    assert rep["rss_mb"] is None and soak.verdict_line(rep, 2).endswith("(< 1 % missed: not measured)")


@pytest.mark.parametrize("flags", [["--agents-per-process", "0"], ["--agents-per-process", "x"], ["--n", "0"],
                                   ["--minutes", "-1"]])
def test_bad_input_is_one_line_and_exit_2(flags):
    p = subprocess.run([sys.executable, "-m", "bearing_as_sim.bench", "soak", *flags], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and p.stderr.strip().count("\n") <= 1 and "error:" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(180)
def test_a_short_soak_reports_and_judges(ros_env, tmp_path):
    """A run of 6 s at N = 3, K = 2: the progress lines, the verdict line and the JSON line with every figure."""
    p = subprocess.run([sys.executable, "-m", "bearing_as_sim.bench", "soak", "--n", "3", "--minutes", "0.1",
                        "--every", "1", "--agents-per-process", "2", "--graph", "cycle", "--domain-id",
                        ros_env["ROS_DOMAIN_ID"], "--out", str(tmp_path / "soak")], env=ros_env, capture_output=True,
                       text=True, timeout=170)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.strip().splitlines()
    assert lines[0].startswith("bench soak: N=3 K=2 cycle 50 Hz for 6 s") and "running" in lines
    assert any(line.startswith("t=") and "RSS agents" in line for line in lines)
    assert lines[-2].startswith("soak N=3 K=2 ") and "(< 1 % missed: " in lines[-2]
    rep = json.loads(lines[-1])
    assert rep["status"] == "completed" and rep["steps"] == 300 and rep["agent_processes"] == 2
    assert rep["rss_mb"]["agents_end"] > 0 and rep["rss_mb"]["sim_end"] > 0 and rep["cpu_per_agent"] > 0
    assert rep["latency_ms"]["p99"] >= rep["latency_ms"]["p50"] > 0
