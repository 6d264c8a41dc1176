"""A rogue participant on the domain of a run (rogue_peer.py, a separate process) changes nothing.

- Without --auth, the window rule: the forged NeighborState of "drone 1" (step 2^62, p_hat 9 km away), sent
  from before discovery to the end, is rejected (out_of_window) and the lockstep run equals the clean one.
- With --auth, in lockstep: forged, wrong-key, replayed and future-step messages on every drone topic of the
  run; the result equals the clean run's to 1e-9 and every attack shows in the rejection counts.
- With --auth, in realtime: the same attacks; none of the forged values (p_hat 9 km away, commands of 5 m/s)
  reaches the simulator or an estimate, and the counts show every attack.
- The same lockstep attack without --auth (slow): the run no longer equals the clean one -- the test above
  can fail.
The clean lockstep reference is `--transport inproc` (the DDS lockstep run equals it: test_ros_lockstep.py).
"""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ros_bringup_helpers import bringup_cmd, wait_for_text

TOL = 1e-9
ROGUE = [sys.executable, str(Path(__file__).with_name("rogue_peer.py"))]
FINALS = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed", "min_distance")
SIGNED_REASONS = ("bad_signature", "unknown_key", "replayed", "out_of_window")
ATTACKS = "forged,wrong-key,replay,future"


def lockstep_args(duration):
    return ["--n", 5, "--graph", "cycle", "--method", "as", "--mode", "lockstep", "--duration", duration,
            "--seed", 3, "--rounds", 2, "--record-every", 10, "--step-timeout", 20]


def run_with_rogue(spawn, ros_env, tmp_path, args, attacks, dt, *, auth):
    """The bringup with `args` and a rogue sending `attacks`; returns (summary, series, rogue report)."""
    go, report = tmp_path / "go", tmp_path / "rogue.json"
    rogue = spawn(ROGUE + ["--n", 5, "--seed", 3, "--dt", dt, "--attacks", attacks, "--go", go,
                           "--report", report], env=ros_env, name="rogue")
    dds = spawn(bringup_cmd(tmp_path / "dds", *args, *(["--auth"] if auth else [])), env=ros_env, name="dds")
    # endpoints of the rogue made before the run starts would count as the run's own matches (docs/ros.md,
    # "Threat model"): the attacks on every topic begin once the simulator has started
    assert wait_for_text(dds, "discovery done: running", 120), dds.stdout_text() + dds.stderr_text()
    go.touch()
    code = dds.wait(timeout=150)
    assert rogue.poll() is None, rogue.stderr_text()
    summary = json.loads((tmp_path / "dds" / "summary.json").read_text())
    assert code == 0 or not auth, (code, dds.stderr_text())
    rogue.send_signal(2)
    rogue.wait(timeout=20)
    series = dict(np.load(tmp_path / "dds" / "series.npz")) if (tmp_path / "dds" / "series.npz").exists() else {}
    return summary, series, json.loads(report.read_text())


def clean_run(spawn, ros_env, tmp_path, args):
    return spawn(bringup_cmd(tmp_path / "clean", *args, "--transport", "inproc"), env=ros_env, name="clean")


def assert_nothing_forged_accepted(summary):
    """Each receiver accepted at most as many messages on a topic as the topic's owner published (each
    signed with a new sequence number), and it accepted some on every topic it reads."""
    auth = summary["auth"]
    published = auth["published"]
    for receiver, topics in auth["accepted"].items():
        assert topics, receiver
        for topic, k in topics.items():
            assert 0 < k <= published[topic], (receiver, topic, k, published[topic])


def equal_to_clean(a, sa, tmp_path) -> list:
    """The keys on which run `a` (summary, series) differs from the clean run by more than TOL."""
    b = json.loads((tmp_path / "clean" / "summary.json").read_text())
    sb = np.load(tmp_path / "clean" / "series.npz")
    bad = [k for k in FINALS if a.get(k) is None or abs(a[k] - b[k]) > TOL * max(1.0, abs(b[k]))]
    if a.get("p_final") is None or np.max(np.abs(np.array(a["p_final"]) - np.array(b["p_final"]))) > TOL:
        bad.append("p_final")
    for k in ("lambda4", "estimation_error", "formation_error", "lambda4_hat"):
        if k not in sa or sa[k].shape != sb[k].shape or np.max(np.abs(sa[k] - sb[k])) > TOL:
            bad.append(k)
    return bad


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(200)
def test_forged_future_step_changes_nothing_without_keys(ros_env, spawn, tmp_path):
    args = lockstep_args(1.0)
    clean = clean_run(spawn, ros_env, tmp_path, args)
    a, sa, rogue = run_with_rogue(spawn, ros_env, tmp_path, args, "forged-step", 0.01, auth=False)
    assert clean.wait(timeout=60) == 0, clean.stderr_text()
    assert a["status"] == "completed" and a["steps"] == 100, (a["status"], a["error"])
    assert rogue["sent"]["forged-step"] > 0
    # drone 1's neighbours (0 and 2) rejected it for the window, and never as not newer: drone 1's real
    # messages were all accepted, nobody fell silent
    by_drone = {e["id"]: e["rejected_by_reason"] for e in a["agents"]}
    assert by_drone[0]["out_of_window"] > 0 and by_drone[2]["out_of_window"] > 0, by_drone
    assert a["rejected_by_reason"]["not_newer"] == 0 and a["auth"]["signed"] is False
    assert equal_to_clean(a, sa, tmp_path) == []


# slow: 45-80 s on a loaded 2-core machine (the rogue's own CPU, ~1000 messages/s, slows every process)
@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(250)
def test_rogue_changes_nothing_with_keys_lockstep(ros_env, spawn, tmp_path):
    args = lockstep_args(2.0)
    clean = clean_run(spawn, ros_env, tmp_path, args)
    a, sa, rogue = run_with_rogue(spawn, ros_env, tmp_path, args, ATTACKS, 0.01, auth=True)
    assert clean.wait(timeout=60) == 0, clean.stderr_text()
    assert a["status"] == "completed" and a["auth"]["signed"] is True
    assert all(rogue["sent"][k] > 0 for k in ATTACKS.split(",")), rogue
    counts = a["rejected_by_reason"]
    assert all(counts[k] > 0 for k in SIGNED_REASONS), counts
    # nothing got past the signatures into the receivers' audit (a forged state with a real tag would show
    # there as not_newer, against the real one or the forged one)
    assert counts["not_newer"] == counts["non_neighbor"] == counts["size"] == 0, counts
    assert_nothing_forged_accepted(a)
    assert equal_to_clean(a, sa, tmp_path) == []


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(250)
def test_rogue_changes_nothing_with_keys_realtime(ros_env, spawn, tmp_path):
    args = ["--n", 5, "--graph", "cycle", "--method", "as", "--mode", "realtime", "--rate", 50, "--duration", 2.0,
            "--seed", 3, "--step-timeout", 20]
    a, sa, rogue = run_with_rogue(spawn, ros_env, tmp_path, args, ATTACKS, 0.02, auth=True)
    assert a["status"] == "completed", (a["status"], a["error"])
    assert all(rogue["sent"][k] > 0 for k in ATTACKS.split(",")), rogue
    counts = a["rejected_by_reason"]
    assert all(counts[k] > 0 for k in SIGNED_REASONS), counts
    assert_nothing_forged_accepted(a)
    assert np.all(np.abs(np.array(a["p_hat_final"])) < 1000.0)   # a forged estimate is 9 km away


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(250)
def test_the_same_rogue_corrupts_a_run_without_keys(ros_env, spawn, tmp_path):
    """The lockstep test with --auth removed fails: the forged messages are taken."""
    args = lockstep_args(3.0)
    clean = clean_run(spawn, ros_env, tmp_path, args)
    a, sa, rogue = run_with_rogue(spawn, ros_env, tmp_path, args, ATTACKS, 0.01, auth=False)
    assert clean.wait(timeout=60) == 0, clean.stderr_text()
    assert rogue["sent"]["forged"] > 0
    assert a["status"] != "completed" or equal_to_clean(a, sa, tmp_path) != []
