"""`python -m bearing_as_sim.study`: the study.json contract on a tiny study, the paired statistics against
a hand computation, and one-line errors (exit 2) for bad input."""
from __future__ import annotations

import json
import subprocess
import sys
import types

import numpy as np
import pytest

from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli import study as S

KEYS = ("graph", "dt", "method", "task", "profile", "runs", "estimation_error_final", "formation_error_final",
        "formation_error_yawfree_final", "lambda4_final", "peak_speed", "chatter", "paired_vs_clf",
        "paired_vs_rotating_clf", "fov", "sensing_range", "sensing_edges_mean", "rigid_fraction", "yaw_law",
        "as_law")


def run(*argv):
    """The real command in a child process (its exit code and stderr)."""
    return subprocess.run([sys.executable, "-m", "bearing_as_sim.study", *argv], capture_output=True, text=True,
                          timeout=600)


def run_inproc(capsys, *argv):
    """The same command's main in this process (no interpreter start-up): exit code, stdout, stderr."""
    rc = cli_common.run_cli(S.main, [str(a) for a in argv])
    out, err = capsys.readouterr()
    return types.SimpleNamespace(returncode=rc, stdout=out, stderr=err)


def test_tiny_study_writes_the_contract(tmp_path):
    out = tmp_path / "s"
    r = run("--graphs", "cycle", "--runs", "2", "--duration", "0.4", "--dts", "0.01,0.005", "--out", str(out),
            "--no-progress")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "study.json").read_text())
    assert doc["schema"] == 1 and "git_commit" in doc["provenance"]
    cells = doc["cells"]
    assert len(cells) == 1 * 2 * 2 * 3 * 2       # graphs x dts x methods x tasks x profiles
    for c in cells:
        assert set(KEYS) <= set(c), set(KEYS) - set(c)
        assert c["runs"] == 2
        for key in ("estimation_error_final", "lambda4_final", "chatter", "sensing_edges_mean", "rigid_fraction"):
            assert set(c[key]) == {"mean", "std"}
        # the default sensor: every edge of the 7-cycle seen, never rigid (14 < 3N - 4 = 17)
        assert (c["fov"], c["sensing_range"]) == (360.0, 0.0)
        assert c["sensing_edges_mean"] == {"mean": 7.0, "std": 0.0} and c["rigid_fraction"]["mean"] == 0.0
        if c["method"] == "clf":
            assert c["paired_vs_clf"] is None and c["paired_vs_rotating_clf"] is None
        else:
            p = c["paired_vs_clf"]
            assert p["baseline"] == {"method": "clf", "task": c["task"]}
            assert set(p) == {"baseline", "lambda4_ratio_median", "estimation_error_diff", "formation_error_diff",
                              "wins"}
            assert c["paired_vs_rotating_clf"]["baseline"] == {"method": "clf", "task": "rotating"}
    # the paired mean difference is the difference of the two cells' means (same seeds, same runs)
    for c in cells:
        if c["method"] != "as":
            continue
        base = next(b for b in cells if b["method"] == "clf" and
                    (b["graph"], b["dt"], b["task"], b["profile"]) == (c["graph"], c["dt"], c["task"], c["profile"]))
        assert c["paired_vs_clf"]["estimation_error_diff"]["mean"] == pytest.approx(
            c["estimation_error_final"]["mean"] - base["estimation_error_final"]["mean"], abs=1e-12)
    assert (out / "study.png").stat().st_size > 1000
    assert "| cycle | realistic | 0.005 | rotating | AS |" in (out / "study.md").read_text()
    assert "rigid fraction" not in (out / "study.md").read_text()   # no sensor columns without a sweep


def test_sensor_sweep_cells(tmp_path, capsys):
    """--fovs / --sensing-ranges: one cell per sensor; limited cameras report the engine's records, the
    default sensor the whole graph (rbr: 11 edges, rigid)."""
    out = tmp_path / "s"
    r = run_inproc(capsys, "--graphs", "rbr", "--runs", "2", "--duration", "2", "--dts", "0.01", "--profiles", "paper",
            "--tasks", "oriented", "--fovs", "360,90", "--sensing-ranges", "0,3", "--out", str(out),
            "--no-progress", "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "study.json").read_text())
    assert doc["schema"] == 1 and doc["config"]["fovs"] == [360.0, 90.0] and doc["config"]["sensing_ranges"] == [0.0, 3.0]
    cells = doc["cells"]
    assert sorted({(c["fov"], c["sensing_range"]) for c in cells}) == [(90.0, 0.0), (90.0, 3.0), (360.0, 0.0),
                                                                         (360.0, 3.0)]
    assert len(cells) == 4 * 2
    for c in cells:
        assert set(KEYS) <= set(c)
        if (c["fov"], c["sensing_range"]) == (360.0, 0.0):
            assert c["sensing_edges_mean"] == {"mean": 11.0, "std": 0.0}
            assert c["rigid_fraction"] == {"mean": 1.0, "std": 0.0}
        else:
            assert 0.0 <= c["sensing_edges_mean"]["mean"] <= 11.0
            assert 0.0 <= c["rigid_fraction"]["mean"] <= 1.0
        if c["method"] == "as":   # paired with CLF-only of the same sensor
            base = next(b for b in cells if b["method"] == "clf" and (b["fov"], b["sensing_range"]) ==
                        (c["fov"], c["sensing_range"]))
            assert c["paired_vs_clf"]["estimation_error_diff"]["mean"] == pytest.approx(
                c["estimation_error_final"]["mean"] - base["estimation_error_final"]["mean"], abs=1e-12)
    # a 90 deg camera does lose edges
    assert min(c["sensing_edges_mean"]["mean"] for c in cells if c["fov"] == 90.0) < 11.0
    text = (out / "study.md").read_text()
    assert "| F [deg] | R_s [m] | sensing edges | rigid fraction |" in text and "| 90 | 3 |" in text


def test_sweep_defaults_and_the_paper_sensor_cells(tmp_path, capsys):
    """A sensor sweep defaults to the tasks oriented, yaw-free and the paper profile; its cells of the paper's
    sensor come from their own batch on the unlimited law's code path, so they equal the study without a
    sweep bit for bit."""
    common = ("--graphs", "cycle", "--runs", "2", "--duration", "1", "--dts", "0.01", "--no-progress",
              "--no-figures", "--workers", "1")
    r = run_inproc(capsys, *common, "--fovs", "360,120", "--out", str(tmp_path / "sweep"))
    assert r.returncode == 0, r.stderr
    sweep = json.loads((tmp_path / "sweep" / "study.json").read_text())
    assert sweep["config"]["tasks"] == ["oriented", "yaw-free"] and list(sweep["config"]["profiles"]) == ["paper"]
    assert {(c["task"], c["profile"], c["fov"]) for c in sweep["cells"]} == {
        (t, "paper", f) for t in ("oriented", "yaw-free") for f in (360.0, 120.0)}
    r = run_inproc(capsys, *common, "--tasks", "oriented,yaw-free", "--profiles", "paper",
                   "--out", str(tmp_path / "plain"))
    assert r.returncode == 0, r.stderr
    plain = json.loads((tmp_path / "plain" / "study.json").read_text())
    assert [c for c in sweep["cells"] if c["fov"] == 360.0] == plain["cells"]
    assert plain["config"]["tasks"] == ["oriented", "yaw-free"]
    # no sweep: all tasks, profiles
    r = run_inproc(capsys, *common, "--out", str(tmp_path / "default"), "--duration", "0.05")
    assert r.returncode == 0, r.stderr
    cfg = json.loads((tmp_path / "default" / "study.json").read_text())["config"]
    assert cfg["tasks"] == list(S.TASKS) and list(cfg["profiles"]) == list(S.DEFAULT_PROFILES)


def test_yaw_laws_add_as_cells_for_the_limited_cameras(tmp_path, capsys):
    """--yaw-laws gradient,centroid: one AS cell per heading law for each limited camera, each paired with the
    one CLF-only cell of that camera (CLF-only has one law); the paper's sensor has no heading (yaw_law None)."""
    out = tmp_path / "y"
    r = run_inproc(capsys, "--graphs", "rbr", "--runs", "2", "--duration", "1", "--dts", "0.01", "--tasks", "oriented",
            "--fovs", "360,120", "--yaw-laws", "gradient,centroid", "--out", str(out), "--no-progress",
            "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "study.json").read_text())
    assert doc["config"]["yaw_laws"] == ["gradient", "centroid"]
    got = sorted((c["fov"], c["method"], str(c["yaw_law"])) for c in doc["cells"])
    assert got == [(120.0, "as", "centroid"), (120.0, "as", "gradient"), (120.0, "clf", "centroid"),
                   (360.0, "as", "None"), (360.0, "clf", "None")]
    clf = next(c for c in doc["cells"] if c["fov"] == 120.0 and c["method"] == "clf")
    for c in doc["cells"]:
        if c["method"] == "as" and c["fov"] == 120.0:
            assert c["paired_vs_clf"]["estimation_error_diff"]["mean"] == pytest.approx(
                c["estimation_error_final"]["mean"] - clf["estimation_error_final"]["mean"], abs=1e-12)
    a, b = (next(c for c in doc["cells"] if c["fov"] == 120.0 and c["yaw_law"] == law and c["method"] == "as")
            for law in ("gradient", "centroid"))
    assert a["estimation_error_final"] != b["estimation_error_final"]   # the heading law does act
    assert "| AS, centroid yaw |" in (out / "study.md").read_text()


def test_as_laws_add_as_cells_paired_with_the_same_clf_cells(tmp_path, capsys):
    """--as-laws paper,smooth: one AS cell per law (key as_law; None for CLF-only), each paired with the one
    CLF-only cell of its task and with the rotating CLF-only cell; --clf-only-tasks rotating leaves only the
    baseline on that task."""
    out = tmp_path / "a"
    r = run_inproc(capsys, "--graphs", "rbr", "--runs", "2", "--duration", "1", "--dts", "0.01", "--profiles", "vehicle",
                   "--tasks", "yaw-free,rotating", "--clf-only-tasks", "rotating", "--as-laws", "paper,smooth",
                   "--out", str(out), "--no-progress", "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "study.json").read_text())
    assert doc["config"]["as_laws"] == ["paper", "smooth"] and doc["config"]["clf_only_tasks"] == ["rotating"]
    got = sorted((c["task"], c["method"], str(c["as_law"])) for c in doc["cells"])
    assert got == [("rotating", "clf", "None"), ("yaw-free", "as", "paper"), ("yaw-free", "as", "smooth"),
                   ("yaw-free", "clf", "None")]
    cell = {(c["task"], c["method"], c["as_law"]): c for c in doc["cells"]}
    for law in ("paper", "smooth"):
        c = cell[("yaw-free", "as", law)]
        for key, base in (("paired_vs_clf", cell[("yaw-free", "clf", None)]),
                          ("paired_vs_rotating_clf", cell[("rotating", "clf", None)])):
            assert c[key]["estimation_error_diff"]["mean"] == pytest.approx(
                c["estimation_error_final"]["mean"] - base["estimation_error_final"]["mean"], abs=1e-12)
    assert cell[("yaw-free", "as", "paper")]["chatter"] != cell[("yaw-free", "as", "smooth")]["chatter"]
    assert "| AS smooth |" in (out / "study.md").read_text()


def test_paired_against_hand_computation():
    a = {"estimation_error_final": np.array([0.1, 0.5, 0.2]), "lambda4_final": np.array([2.0, 3.0, 8.0]),
         "formation_error_final": np.array([1.0, 1.0, 1.0]), "formation_error_yawfree_final": np.array([0.1, 0.2, 0.3])}
    b = {"estimation_error_final": np.array([0.2, 0.4, 0.4]), "lambda4_final": np.array([1.0, 1.0, 1.0]),
         "formation_error_final": np.array([2.0, 2.0, 2.0]), "formation_error_yawfree_final": np.array([0.3, 0.3, 0.3])}
    p = S.paired(a, "oriented", b, "oriented")
    assert p["wins"] == 2 and p["lambda4_ratio_median"] == 3.0
    d = np.array([-0.1, 0.1, -0.2])
    assert p["estimation_error_diff"]["mean"] == pytest.approx(d.mean())
    assert p["estimation_error_diff"]["sem"] == pytest.approx(d.std(ddof=1) / np.sqrt(3))
    assert p["formation_error_diff"]["mean"] == pytest.approx(-1.0)
    # against a rotating baseline the formation errors compared are the rotation-free ones
    assert S.paired(a, "oriented", b, "rotating")["formation_error_diff"]["mean"] == pytest.approx(-0.1)


@pytest.mark.parametrize("argv, text", [
    (["--rotation-rate", "nan"], "--rotation-rate"),
    (["--rotation-rate", "0"], "--rotation-rate"),
    (["--tasks", "oriented,spin"], "unknown 'spin'"),
    (["--profiles", "lab"], "unknown 'lab'"),
    (["--runs", "0"], "--runs"),
    (["--dts", "0.01,0.003"], "whole number of steps"),
    (["--graphs", "custom"], "unknown 'custom'"),
    (["--fovs", "0"], "--fovs: fov must be in (0, 360]"),
    (["--fovs", "360,wide"], "--fovs: 'wide' is not a number"),
    (["--yaw-laws", "gradient,north"], "--yaw-laws: unknown 'north'"),
    (["--as-laws", "paper,soft"], "--as-laws: unknown 'soft'"),
    (["--clf-only-tasks", "spin"], "--clf-only-tasks: unknown 'spin'"),
    (["--sensing-ranges", "-1"], "--sensing-ranges: sensing_range must be a non-negative"),
])
def test_bad_input_is_one_line_exit_2(argv, text, tmp_path, capsys):
    rc = cli_common.run_cli(S.main, [*argv, "--duration", "1", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and text in lines[0], err
    assert not (tmp_path / "x").exists()


def test_bad_input_through_the_real_entry_point(tmp_path):
    """The command itself (not only main): exit code 2 and one line, no traceback."""
    r = run("--runs", "0", "--duration", "1", "--out", str(tmp_path / "x"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "--runs" in lines[0], r.stderr
