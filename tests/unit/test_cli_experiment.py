"""The experiment CLI end to end on a tiny case, the output layout, atomic outputs, batched = one at a time."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import types

import numpy as np
import pytest

from bearing_as_agent.core.params import Params
from bearing_as_agent.core.scenario import initial_conditions
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli import experiment

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
PYTHONPATH = os.pathsep.join([os.path.join(ROOT, "ros_ws", "src", "bearing_as_agent"),
                              os.path.join(ROOT, "ros_ws", "src", "bearing_as_sim"),
                              os.environ.get("PYTHONPATH", "")])
TINY = ["--runs", "2", "--duration", "2", "--seed", "3", "--no-progress"]
M_KEYS = {"runs", "lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed"}


def run_cli(*argv):
    """The real command in a child process (its exit code, stdout and stderr)."""
    return subprocess.run([sys.executable, "-m", "bearing_as_sim.experiment", *argv], capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, PYTHONPATH=PYTHONPATH))


def run_inproc(capsys, main, *argv):
    """A command's main in this process (no interpreter start-up): exit code, stdout, stderr."""
    rc = cli_common.run_cli(main, [str(a) for a in argv])
    out, err = capsys.readouterr()
    return types.SimpleNamespace(returncode=rc, stdout=out, stderr=err)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp") / "out"
    proc = run_cli(*TINY, "--graphs", "line,cycle,rbr", "--workers", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_summary_json_layout(tiny_run):
    out, proc = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"schema", "provenance", "config", "results"}
    assert summary["schema"] == 1
    prov = summary["provenance"]
    assert "git_commit" in prov and prov["package_versions"]["numpy"] == np.__version__
    assert set(summary["config"]["params"]) == set(Params().to_dict())
    assert summary["config"]["params"]["duration"] == 2.0
    assert summary["config"]["seeds"] == [3, 4]
    assert set(summary["results"]) == {"line", "cycle", "rbr"}
    for graph, by_method in summary["results"].items():
        assert set(by_method) == {"as", "clf"}
        for m in by_method.values():
            assert M_KEYS <= set(m)
            assert m["runs"] == 2
            for key in M_KEYS - {"runs"}:
                assert set(m[key]) == {"mean", "std"}
                assert np.isfinite(m[key]["mean"]) and m[key]["std"] >= 0
    assert "line" in proc.stdout and "CLF-only" in proc.stdout  # the printed table


def test_summary_matches_the_timeseries(tiny_run):
    out, _ = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    ts = np.load(out / "timeseries.npz")
    assert ts["seeds"].tolist() == [3, 4]
    for graph in ("line", "cycle", "rbr"):
        for method in ("as", "clf"):
            m = summary["results"][graph][method]
            for key in ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed"):
                x = ts[f"{graph}/{method}/{key}"]
                assert x.shape == (2,)
                assert m[key]["mean"] == pytest.approx(np.mean(x), rel=1e-12)
                assert m[key]["std"] == pytest.approx(np.std(x, ddof=1), rel=1e-12, abs=1e-15)
            t = ts[f"{graph}/{method}/t"]
            assert t[0] == 0.0 and t[-1] == pytest.approx(2.0)
            lam = ts[f"{graph}/{method}/lambda4"]
            assert lam.shape == (2, t.size)
            np.testing.assert_allclose(lam[:, -1], ts[f"{graph}/{method}/lambda4_final"], rtol=1e-12)
            assert np.all(ts[f"{graph}/{method}/peak_speed"] >= ts[f"{graph}/{method}/max_speed"].max(axis=1)
                          - 1e-12)


def test_same_seeds_for_every_graph_and_method(tiny_run):
    """Run r starts from seed s + r: the estimation error at t = 0 is the same for every graph and method
    and equals the metric of core.scenario's initial conditions (computed here independently)."""
    out, _ = tiny_run
    ts = np.load(out / "timeseries.npz")
    params = Params(duration=2.0)
    expected = []
    for seed in (3, 4):
        p0, ph0 = initial_conditions(seed, params)
        e = ph0 - p0
        expected.append(np.mean(np.linalg.norm(e - e.mean(axis=0), axis=1)))
    for graph in ("line", "cycle", "rbr"):
        for method in ("as", "clf"):
            np.testing.assert_allclose(ts[f"{graph}/{method}/estimation_error"][:, 0], expected, rtol=1e-9)


def test_figures_written_small(tiny_run):
    out, _ = tiny_run
    for graph in ("line", "cycle", "rbr"):
        data = (out / f"{graph}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) < 300_000
    assert not [n for n in os.listdir(out) if n.startswith(".partial")]


def test_batched_equals_one_at_a_time_through_the_cli(tiny_run, tmp_path, capsys):
    """Run 1 of the 2-run batch (all graphs and methods in one batch split over 2 processes, seed 4)
    equals a 1-run experiment with seed 4 simulated alone, job by job, in one process."""
    out, _ = tiny_run
    proc = run_inproc(capsys, experiment.main, "--runs", "1", "--duration", "2", "--seed", "4", "--no-progress",
                      "--no-figures", "--graphs", "line,rbr", "--workers", "1", "--no-batch-all",
                      "--out", tmp_path / "one")
    assert proc.returncode == 0, proc.stderr
    batch = np.load(out / "timeseries.npz")
    one = np.load(tmp_path / "one" / "timeseries.npz")
    for graph in ("line", "rbr"):
        for method in ("as", "clf"):
            for key in ("lambda4", "estimation_error", "formation_error", "max_speed", "peak_speed",
                        "p_final", "p_hat_final"):
                np.testing.assert_allclose(one[f"{graph}/{method}/{key}"][0], batch[f"{graph}/{method}/{key}"][1],
                                           rtol=1e-9, atol=1e-12, err_msg=f"{graph}/{method}/{key}")


def test_dt_study_tiny(tmp_path, capsys):
    out = tmp_path / "dt"
    proc = run_inproc(capsys, experiment.main, "--runs", "2", "--duration", "1", "--no-progress", "--graphs", "cycle",
                      "--workers", "1", "--dt-study", "0.02,0.01", "--out", out)
    assert proc.returncode == 0, proc.stderr
    study = json.loads((out / "dt_study.json").read_text())
    assert study["schema"] == 1 and study["dt"] == [0.02, 0.01]
    for method in ("as", "clf"):
        entries = study["results"]["cycle"][method]
        assert len(entries) == 2 and all(M_KEYS <= set(m) for m in entries)
    assert (out / "dt_study.png").read_bytes()[:4] == b"\x89PNG"
    assert "0.02" in proc.stdout and "0.01" in proc.stdout


def _fake_result(graph, params, seeds, method, record_every=1, **_):
    steps = params.steps
    t = np.arange(0, steps + 1, record_every) * params.dt
    r = len(seeds)
    series = {k: np.ones((r, t.size)) for k in ("lambda4", "lambda5", "estimation_error", "formation_error",
                                                "max_speed")}
    finals = {k: np.ones(r) for k in ("lambda4_final", "estimation_error_final", "formation_error_final",
                                      "peak_speed")}
    return dict(series, **finals, t=t)


def test_failed_run_leaves_no_output(tmp_path, capsys):
    """A simulator failure on the second graph: nothing is written (no summary, no partial folder)."""
    calls = []

    def failing(graph, params, seeds, method, **kw):
        calls.append(graph.name)
        if graph.name == "cycle":
            raise RuntimeError("simulated failure")
        return _fake_result(graph, params, seeds, method, **kw)

    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        experiment.main(["--runs", "2", "--duration", "0.5", "--out", str(out), "--no-progress"], simulate=failing)
    assert "cycle" in calls
    assert not out.exists() or os.listdir(out) == []


def test_failed_figure_leaves_previous_results_untouched(tmp_path, monkeypatch):
    out = tmp_path / "out"
    argv = ["--runs", "2", "--duration", "0.5", "--out", str(out), "--no-progress", "--graphs", "line"]
    assert experiment.main(argv, simulate=_fake_result) == 0
    before = {n: (out / n).read_bytes() for n in os.listdir(out)}
    from bearing_as_sim.cli import figures

    def broken(*a, **k):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(figures, "experiment_figure", broken)
    with pytest.raises(RuntimeError):
        experiment.main(argv + ["--seed", "9"], simulate=_fake_result)
    assert {n: (out / n).read_bytes() for n in os.listdir(out)} == before


def test_std_is_the_sample_std():
    s = experiment.stat([1.0, 2.0, 4.0])
    assert s["mean"] == pytest.approx(7 / 3)
    assert s["std"] == pytest.approx(np.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2))
    assert experiment.stat([5.0])["std"] is None  # undefined for one run: null in the JSON


def test_progress_bar_reaches_the_total(tmp_path, capsys):
    seen = []

    def counting(graph, params, seeds, method, progress=None, **kw):
        for _ in range(params.steps):
            progress(1)
        seen.append(params.steps)
        return _fake_result(graph, params, seeds, method, **kw)

    rc = cli_common.run_cli(lambda a: experiment.main(a, simulate=counting),
                            ["--runs", "1", "--duration", "0.5", "--graphs", "line", "--out", str(tmp_path / "o"),
                             "--no-figures"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "100/100" in err.replace(" ", "") and seen == [50, 50]


def test_figures_cli_redraws_from_saved_results(tiny_run, tmp_path):
    out, _ = tiny_run
    from bearing_as_sim.cli import figures

    assert figures.main([str(out), "--out", str(tmp_path / "figs"), "--graphs", "line,rbr"]) == 0
    assert sorted(os.listdir(tmp_path / "figs")) == ["line.png", "rbr.png"]


def test_run_figure_for_a_single_run(tiny_run, tmp_path):
    out, _ = tiny_run
    from bearing_as_sim.cli import figures

    ts = figures.load_timeseries(str(out / "timeseries.npz"))["cycle"]["as"]
    one = {k: (v[0] if v.ndim == 2 else v) for k, v in ts.items() if k != "t"}
    one["t"] = ts["t"]
    path = tmp_path / "run.png"
    figures.run_figure(one, str(path), title="cycle, run 0")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_bench_experiment_smoke(capsys):
    """`bench experiment` shortened: prints both timings and ends with the JSON line."""
    from bearing_as_sim.bench.__main__ import main as bench

    proc = run_inproc(capsys, bench, "experiment", "--duration", "0.5", "--runs", "2", "--one-runs", "1",
                      "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    last = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"experiment_s", "one_at_a_time_s", "speedup", "peak_memory_mb"} <= set(last)
    assert last["experiment_s"] > 0 and last["one_at_a_time_s"] > 0 and last["peak_memory_mb"] > 0
    # the JSON gives seconds to 1 ms: the ratio of the printed values carries that rounding (a smoke run's
    # batched time is a few tens of ms), on top of the speedup's own 2 decimals
    rounding = 0.0005 / last["experiment_s"] + 0.0005 / last["one_at_a_time_s"]
    assert last["speedup"] == pytest.approx(last["one_at_a_time_s"] / last["experiment_s"], rel=0.01 + rounding)


def test_bench_suite_cpu_smoke_and_bad_forms(capsys):
    """`bench cpu` shortened: one line per form (and their ratio when both ran); a bad --forms is exit 2."""
    from bearing_as_sim.bench.__main__ import main as bench

    base = ["cpu", "--duration", "0.2", "--runs", "1", "--workers", "1"]
    proc = run_inproc(capsys, bench, *base)
    assert proc.returncode == 0, proc.stderr
    assert "[numpy, integrator]" in proc.stdout and "extrapolated to T = 200 s" in proc.stdout
    from bearing_as_sim.engines.kernels import jit as _numba
    if _numba.available():
        assert "[compiled, integrator]" in proc.stdout and "numpy / compiled CPU" in proc.stdout
    bad = run_inproc(capsys, bench, *base, "--forms", "fortran")
    assert bad.returncode == 2 and "--forms" in bad.stderr and "Traceback" not in bad.stderr
    lag = run_inproc(capsys, bench, *base, "--forms", "numpy", "--vehicles", "integrator,lag")
    assert lag.returncode == 0 and "[numpy, lag]" in lag.stdout and "lag / integrator CPU" in lag.stdout
    bad = run_inproc(capsys, bench, *base, "--vehicles", "rotorpy")
    assert bad.returncode == 2 and "--vehicles" in bad.stderr and "Traceback" not in bad.stderr


def test_paired_table_counts_and_differences():
    res = {"g": {"as": {"lambda4_final": np.array([2.0, 4.0]), "estimation_error_final": np.array([0.1, 0.5]),
                        "formation_error_final": np.array([0.2, 0.2])},
                 "clf": {"lambda4_final": np.array([1.0, 1.0]), "estimation_error_final": np.array([0.3, 0.4]),
                         "formation_error_final": np.array([0.3, 0.3])}}}
    text = experiment.format_paired(res)
    row = text.splitlines()[-1].split()
    assert row[0] == "g" and row[1] == "3"                 # mean 3 / mean 1
    assert row[2] == "-0.050" and row[5] == "1/2"          # d = (-0.2, +0.1): mean -0.05, one AS win
    assert row[4] == "0.150"                               # se = std([-0.2, 0.1], ddof=1) / sqrt(2) = 0.15
    assert row[9] == "2/2"


def test_distributed_backend_adds_its_series(tmp_path):
    pytest.importorskip("bearing_as_sim.engines.distributed")
    out = tmp_path / "dist"
    assert experiment.main(["--backend", "distributed", "--runs", "1", "--duration", "0.1", "--graphs", "line",
                            "--methods", "as", "--workers", "1", "--no-progress", "--no-figures",
                            "--out", str(out)]) == 0
    ts = np.load(out / "timeseries.npz")
    assert "line/as/lambda4_hat" in ts.files and ts["line/as/lambda4_hat"].shape == ts["line/as/lambda4"].shape
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["backend"] == "distributed" and set(summary["results"]["line"]) == {"as"}


def test_exact_and_backend_options_reach_simulate(tmp_path):
    seen = {}

    def recording(graph, params, seeds, method, record_every=1, exact=False, **kw):
        seen.update(exact=exact, **kw)
        return _fake_result(graph, params, seeds, method, record_every=record_every)

    assert experiment.main(["--runs", "1", "--duration", "0.5", "--graphs", "line", "--exact", "--no-progress",
                            "--no-figures", "--backend-option", "refresh=7", "--out", str(tmp_path / "o")],
                           simulate=recording) == 0
    assert seen["exact"] is True and seen["refresh"] == 7


def test_options_a_backend_would_ignore_are_rejected(tmp_path, capsys):
    def no_formation(graph, params, seeds, method, record_every=1, **kw):  # a **kwargs catch-all
        return _fake_result(graph, params, seeds, method, record_every=record_every)

    pts = ";".join(f"{i},0,0" for i in range(7))
    rc = cli_common.run_cli(lambda a: experiment.main(a, simulate=no_formation),
                            ["--runs", "1", "--duration", "0.5", "--formation", pts, "--out", str(tmp_path / "o")])
    assert rc == 2 and "--formation is not supported" in capsys.readouterr().err
