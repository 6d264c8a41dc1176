"""--agents-per-process K: K drones' agent nodes in one process. Lockstep runs are bit-identical for every K
(the same summary numbers and series.npz), and every node keeps its own name and namespace."""
import json

import numpy as np
import pytest

from ros_bringup_helpers import bringup_cmd, read_json

N = 5
SUMMARY_KEYS = ("steps", "lambda4_final", "estimation_error_final", "formation_error_final",
                "formation_error_yawfree_final", "peak_speed", "p_final", "p_hat_final", "rejected_messages")


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(150)
def test_lockstep_is_bit_identical_for_every_k(ros_env, spawn, tmp_path):
    args = ["--n", N, "--graph", "cycle", "--mode", "lockstep", "--duration", 1.0, "--seed", 2, "--rounds", 2,
            "--record-every", 5,
            "--step-timeout", 10]  # a loaded machine's slow step is not the point here
    ks = (1, 3, N)
    for k in ks:  # one after the other: runs on one domain would see each other's topics
        proc = spawn(bringup_cmd(tmp_path / f"k{k}", *args, "--agents-per-process", k), env=ros_env, name=f"k{k}")
        assert proc.wait(timeout=120) == 0, (k, proc.stderr_text())
    s = {k: json.loads((tmp_path / f"k{k}" / "summary.json").read_text()) for k in ks}
    for k in ks:
        assert s[k]["status"] == "completed" and s[k]["steps"] == 100
        pids = read_json(tmp_path / f"k{k}" / "processes.json")
        assert len({pids[f"drone_{i}"] for i in range(N)}) == -(-N // k)  # K drones per process
        assert len({a["pid"] for a in s[k]["agents"]}) == -(-N // k)
    for k in ks[1:]:
        for key in SUMMARY_KEYS:
            assert s[k][key] == s[1][key], (k, key)
        a, b = np.load(tmp_path / "k1" / "series.npz"), np.load(tmp_path / f"k{k}" / "series.npz")
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key], equal_nan=True), (k, key)
    assert s[1]["estimation_error_final"] < np.load(tmp_path / "k1" / "series.npz")["estimation_error"][0]
