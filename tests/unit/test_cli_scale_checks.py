"""Scale checks of the shared command line (docs/method.md, "Defaults at larger N"): dense desired formations refused with exit 2,
non-IBR user graphs warned about in one line, 'rigid' and the rbr limit."""
import os
import subprocess
import sys

import numpy as np
import pytest

from bearing_as_sim.cli import bringup
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli import experiment

SHORT = ["--duration", "0.05", "--no-progress"]


def _one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


def _dense(n):
    theta = 2 * np.pi * np.arange(n) / n
    return ";".join(f"{0.5 * np.cos(t):.6f},{0.5 * np.sin(t):.6f},0" for t in theta)   # 0.43 m / 0.26 m


@pytest.mark.parametrize("argv", [["--n", "7", "--formation-radius", "0.3"],       # default circle, 0.26 m
                                  ["--n", "12", "--formation", _dense(12)]])        # user formation, 0.26 m
def test_dense_formation_is_refused_by_the_experiment(argv, tmp_path, capsys):
    rc = cli_common.run_cli(experiment.main, argv + SHORT + ["--runs", "1", "--out", str(tmp_path / "o")])
    assert rc == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "at or below d_safe" in line and "apart" in line
    assert not os.path.exists(tmp_path / "o" / "summary.json")


def test_dense_formation_is_refused_by_the_bringup(tmp_path, capsys):
    rc = bringup.main(["--n", "7", "--formation-radius", "0.3", "--transport", "inproc", "--out",
                       str(tmp_path / "o")])
    assert rc == 2
    assert "at or below d_safe" in _one_error_line(capsys.readouterr().err)


def test_dense_formation_refused_through_the_entry_point(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.experiment", "--n", "7", "--formation-radius", "0.3",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "at or below d_safe" in _one_error_line(r.stderr)


def test_non_ibr_user_graph_gets_one_warning_line(capsys):
    parser = cli_common.make_parser("t", "t")
    _, graphs, ex = cli_common.parse(["--graphs", "line,rbr"], parser)
    assert capsys.readouterr().err == ""          # printed by the command once every flag is checked
    cli_common.print_warnings(ex["warnings"])
    err = capsys.readouterr().err.strip().splitlines()
    assert [g.name for g in graphs] == ["line", "rbr"]
    assert err == ["warning: graph 'line' is not bearing rigid at the desired formation (rank L_beta = 12 < "
                   "3N - 4 = 17): its bearings do not fix the formation"]


def test_default_graph_list_is_not_warned_about(capsys):
    cli_common.parse([], cli_common.make_parser("t", "t"))
    assert capsys.readouterr().err == ""


def test_rigid_graph_from_the_command_line_at_large_n(capsys):
    params, graphs, _ = cli_common.parse(["--graph", "rigid", "--n", "56"], cli_common.make_parser("t", "t"))
    assert graphs[0].name == "rigid" and graphs[0].n == 56
    assert capsys.readouterr().err == ""


def test_rbr_at_large_n_is_a_one_line_error(tmp_path, capsys):
    rc = cli_common.run_cli(experiment.main, ["--graphs", "rbr", "--n", "56", "--out", str(tmp_path / "o")]
                            + SHORT)
    assert rc == 2
    assert "too large for graph 'rbr'" in _one_error_line(capsys.readouterr().err)


def test_bad_input_after_a_warned_graph_is_still_one_line(tmp_path):
    """The rigidity warning waits until every flag is checked: a refused run answers with one error line."""
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.experiment", "--graphs", "line", "--runs", "0",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--runs" in _one_error_line(r.stderr)
