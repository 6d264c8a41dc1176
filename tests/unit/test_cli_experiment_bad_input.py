"""Every bad input gives `error: ...` on one line, exit code 2, no traceback and no output folder content."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli import experiment

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
PYTHONPATH = os.pathsep.join([os.path.join(ROOT, "ros_ws", "src", "bearing_as_agent"),
                              os.path.join(ROOT, "ros_ws", "src", "bearing_as_sim"),
                              os.environ.get("PYTHONPATH", "")])

SEVEN = ";".join(f"{i},0,0" for i in range(7))
COINCIDENT = "0,0,0;0,0,0;" + ";".join(f"{i},1,0" for i in range(5))

# (argv, a word the one-line message must contain)
CASES = {
    "malformed edges": (["--edges", "0-1,1-", "--n", "3"], "edge"),
    "malformed edges text": (["--edges", "0:1", "--n", "3"], "edge"),
    "disconnected": (["--edges", "0-1,2-3", "--n", "4"], "connect"),
    "missing drone": (["--edges", "0-1,1-7"], "7"),
    "self loop": (["--edges", "0-1,1-1", "--n", "2"], "loop"),
    "duplicate edge": (["--edges", "0-1,1-2,1-0", "--n", "3"], "duplicate"),
    "edges without custom": (["--graphs", "line", "--edges", "0-1,1-2", "--n", "3"], "custom"),
    "unknown graph": (["--graphs", "line,star"], "star"),
    "formation size": (["--formation", "0,0,0;1,0,0;0,1,0"], "formation"),
    "formation not numbers": (["--formation", "a,b,c"], "formation"),
    "zero k_e": (["--k-e", "0"], "k_e"),
    "negative rho": (["--rho", "-0.04"], "rho"),
    "zero k": (["--k", "0"], "k"),
    "zero eta": (["--eta", "0"], "eta"),
    "zero gamma": (["--gamma", "0"], "gamma"),
    "zero step": (["--dt", "0"], "dt"),
    "zero horizon": (["--duration", "0"], "duration"),
    "negative horizon": (["--duration", "-5"], "duration"),
    "step too large": (["--dt", "0.5"], "dt"),
    "dt study step too large": (["--dt-study", "0.01,0.5"], "dt"),
    "horizon not whole steps": (["--duration", "1", "--dt", "0.03"], "whole number"),
    "dt study not whole steps": (["--duration", "1", "--dt-study", "0.01,0.03"], "whole number"),
    "dt study not a number": (["--dt-study", "0.01,x"], "dt-study"),
    "coincident initial": (["--initial", COINCIDENT], "coincide"),
    "unreadable config": (["--params", "/nonexistent/p.yaml"], "cannot read"),
    "not a number": (["--runs", "abc"], "runs"),
    "zero runs": (["--runs", "0"], "runs"),
    "unknown flag": (["--bogus", "1"], "bogus"),
    "unknown method": (["--methods", "as,xyz"], "xyz"),
    "bad backend option": (["--backend-option", "rounds"], "KEY=VALUE"),
    "zero vehicle tau": (["--vehicle", "lag", "--vehicle-tau", "0"], "vehicle_tau"),
    "nan vehicle tau": (["--vehicle", "lag", "--vehicle-tau", "nan"], "vehicle_tau"),
    "inf vehicle tau": (["--vehicle-tau", "inf"], "vehicle_tau"),
    "negative a_max": (["--vehicle", "lag", "--a-max", "-1"], "a_max"),
    "nan a_max": (["--vehicle", "lag", "--a-max", "nan"], "a_max"),
    "unknown vehicle": (["--vehicle", "boat"], "vehicle"),
    "rotorpy in the batched backend": (["--vehicle", "rotorpy"], "rotorpy"),
    "unknown AS law": (["--as-law", "soft"], "--as-law"),
    "zero AS modes": (["--as-law", "smooth", "--as-modes", "0"], "as_modes"),
    "too many AS modes": (["--as-law", "smooth", "--as-modes", "19"], "as_modes"),
    "negative rate weight": (["--as-law", "smooth", "--as-rate-weight", "-1"], "as_rate_weight"),
    "nan rate weight": (["--as-law", "smooth", "--as-rate-weight", "nan"], "as_rate_weight"),
    "inf rate weight": (["--as-rate-weight", "inf"], "as_rate_weight"),
}


def _check(rc, err, word, out_dir):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    assert "Traceback" not in err
    assert word.lower() in lines[0].lower(), lines[0]
    assert not os.path.exists(os.path.join(out_dir, "summary.json"))
    assert not os.path.exists(out_dir) or os.listdir(out_dir) == []


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_in_process(name, tmp_path, capsys):
    argv, word = CASES[name]
    out_dir = str(tmp_path / "out")
    # short defaults first (the case's own flags come last and win), so a case that wrongly passed
    # would still finish quickly and then fail the checks
    rc = cli_common.run_cli(experiment.main, ["--runs", "1", "--duration", "0.5", "--out", out_dir,
                                              "--no-progress"] + argv)
    captured = capsys.readouterr()
    _check(rc, captured.err, word, out_dir)


@pytest.mark.parametrize("name", ["disconnected", "step too large", "unreadable config", "not a number"])
def test_bad_input_through_the_real_entry_point(name, tmp_path):
    argv, word = CASES[name]
    out_dir = str(tmp_path / "out")
    proc = subprocess.run([sys.executable, "-m", "bearing_as_sim.experiment", "--runs", "1", "--duration",
                           "0.5", "--out", out_dir, "--no-progress", *argv], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PYTHONPATH=PYTHONPATH))
    _check(proc.returncode, proc.stderr, word, out_dir)


def test_invalid_config_content_through_the_entry_point(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("k_e: 0.1\nnot_a_parameter: 2\n")
    proc = subprocess.run([sys.executable, "-m", "bearing_as_sim.experiment", "--params", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PYTHONPATH=PYTHONPATH))
    _check(proc.returncode, proc.stderr, "not_a_parameter", str(tmp_path / "out"))


def test_missing_backend_is_a_clear_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(experiment.BACKENDS, "distributed", "bearing_as_sim._no_such_backend_module")
    rc = cli_common.run_cli(experiment.main, ["--backend", "distributed", "--runs", "1", "--duration", "0.1",
                                              "--out", str(tmp_path / "out"), "--no-progress"])
    _check(rc, capsys.readouterr().err, "not available", str(tmp_path / "out"))


def test_rotorpy_missing_says_what_to_install(monkeypatch, tmp_path, capsys):
    import sys as _sys
    for mod in [m for m in _sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(_sys.modules, mod)
    monkeypatch.setitem(_sys.modules, "rotorpy", None)       # import rotorpy -> ImportError
    rc = cli_common.run_cli(experiment.main, ["--backend", "distributed", "--vehicle", "rotorpy", "--runs", "1",
                                              "--duration", "0.1", "--out", str(tmp_path / "out"), "--no-progress"])
    _check(rc, capsys.readouterr().err, "pip install rotorpy==3.0.0", str(tmp_path / "out"))
