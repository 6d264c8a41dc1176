"""cli.cluster without a cluster: the chunks of a call give the local batch's numbers bit for bit whatever
the chunking (the engine's part of the identity; the real cluster: tests/integration/test_cluster_loopback.py),
the address grammar, and the one-line errors of the study's and the experiment's --cluster."""
from __future__ import annotations

import importlib
import socket
import subprocess
import sys

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import cluster as CL
from bearing_as_sim.cli.common import CliError, run_cli
from bearing_as_sim.engines import centralized


def chunked(jobs, params, record_every, workers, **options):
    """What Cluster.simulate_many computes, with the chunks run here one after the other."""
    jobs, runs, record_every, options = centralized.prepare(jobs, params, record_every, options)
    parts = CL.chunks(max(len(j.seeds) for j in jobs), workers)
    index = [CL.chunk_runs(runs, c) for c in parts]
    version = CL.project_version()
    results = [CL.run_batch_chunk(version, None, c.index, centralized.__name__, jobs, [runs[q] for q in index[c.index]], params,
                                  record_every, False, options) for c in parts]
    return centralized.split_results(jobs, runs, centralized.merge(index, results, len(runs)))


def assert_identical(a: list[dict], b: list[dict]) -> None:
    for ra, rb in zip(a, b, strict=True):
        assert sorted(ra) == sorted(rb)
        for key in ra:
            assert np.array_equal(ra[key], rb[key], equal_nan=True), key


@pytest.mark.parametrize("profile", [{}, {"u_max": 1.0, "bearing_noise": 0.01}])
def test_chunks_equal_the_local_batch_bit_for_bit(profile):
    P = Params(duration=0.4, dt=0.01, **profile)
    jobs = [(make_graph(g, 7), m, [0, 1, 2, 3, 4]) for g in ("line", "cycle", "rbr") for m in ("as", "clf")]
    local = centralized.simulate_many(jobs, P, record_every=10)
    for workers in (1, 2, 5):   # 5 chunks: one seed each, every job's runs in a batch of its own seed
        assert_identical(chunked(jobs, P, 10, workers), local)
    assert_identical(centralized.simulate_many(jobs, P, record_every=10, workers=2), local)


def test_a_run_alone_equals_the_run_in_any_batch():
    """The cycle's G(0) has a six-fold tie, the line's none: in one batch the line's runs must still take
    their gradients over their own clusters (padded to the batch's largest, 45 of 50 differed from step 3 on),
    so every run equals itself in a batch of its graph only, or alone, and in any chunking, bit for bit."""
    P = Params(duration=0.05, dt=0.01)
    seeds = list(range(50))
    jobs = [(make_graph(g, 7), "as", seeds) for g in ("line", "cycle")]
    batch = centralized.simulate_many(jobs, P, record_every=1)
    for workers in (2, 7):
        assert_identical(chunked(jobs, P, 1, workers), batch)
    for (g, m, _), res in zip(jobs, batch):
        assert_identical([centralized.simulate(g, P, seeds, m, record_every=1)], [res])
        for r in (0, 1):
            alone = centralized.simulate(g, P, [r], m, record_every=1)
            assert_identical([{k: v if k == "t" else v[r:r + 1] for k, v in res.items()}], [alone])


def test_chunks_of_a_sensor_sweep_keep_the_sensing_path():
    """A chunk makes the whole batch's choices: all limited cameras of the study's batch in chunks of one seed."""
    P = Params(duration=0.3, dt=0.01)
    jobs = [(make_graph("rbr", 7), m, [0, 1, 2], s) for s in ((120.0, 0.0), (360.0, 5.0)) for m in ("as", "clf")]
    assert_identical(chunked(jobs, P, 10, 3), centralized.simulate_many(jobs, P, record_every=10))


def test_chunks_cover_every_seed_once():
    for seeds in (1, 2, 7, 50):
        for workers in (1, 2, 3, 8, 64):
            parts = CL.chunks(seeds, workers)
            assert len(parts) == min(seeds, workers)
            assert [c.lo for c in parts][0] == 0 and parts[-1].hi == seeds
            assert all(a.hi == b.lo for a, b in zip(parts, parts[1:]))
            sizes = [c.hi - c.lo for c in parts]
            assert max(sizes) - min(sizes) <= 1 and min(sizes) >= 1


def test_address_grammar():
    assert CL.parse_address("tcp://127.0.0.1:8786") == ("tcp", "tcp://127.0.0.1:8786")
    assert CL.parse_address("tcp://node-3.lab:8786") == ("tcp", "tcp://node-3.lab:8786")
    assert CL.parse_address("local:4") == ("local", 4)
    for bad in ("127.0.0.1:8786", "tcp://host", "tcp://host:0", "tcp://host:70000", "local:", "local:x",
                "udp://h:1", ""):
        with pytest.raises(CliError, match="is not an address"):
            CL.parse_address(bad)
    with pytest.raises(CliError, match="at least 1 worker"):
        CL.parse_address("local:0")


def test_project_version_names_code_and_libraries():
    v = CL.project_version()
    assert v == CL.project_version() and "numpy " in v and "+" in v


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("module", ["study", "experiment"])
@pytest.mark.parametrize("argv,message", [
    (["--cluster", "tcp://127.0.0.1"], "is not an address"),
    (["--cluster", "local:0"], "local:0: a LocalCluster needs at least 1 worker"),
    (["--cluster", "local:2", "--cluster-timeout", "0"], "--cluster-timeout must be a positive number"),
])
def test_bad_cluster_flags_are_one_line(module, argv, message, capsys):
    main = importlib.import_module(f"bearing_as_sim.cli.{module}").main
    assert run_cli(main, ["--runs", "1", "--no-progress", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err


def test_unreachable_scheduler_is_one_line_naming_the_address(tmp_path):
    """In a process of its own: a Dask client, even one that never connected, leaves its IO loop thread
    behind, and later tests fork."""
    address = f"tcp://127.0.0.1:{_free_port()}"     # nothing listens there
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.study", "--runs", "1", "--cluster", address,
                        "--cluster-timeout", "1", "--out", str(tmp_path / "s")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr == f"error: --cluster {address}: no Dask scheduler answered within 1 s\n"
    assert not (tmp_path / "s").exists()


def test_the_slurm_script_of_the_docs_parses():
    """docs/performance.md's dask-jobqueue script (no SLURM here: checked as text): valid Python that hands
    the SLURM cluster's scheduler to the study's --cluster."""
    import ast
    import re
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "docs" / "performance.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "dask_jobqueue" in b]
    assert len(blocks) == 1
    tree = ast.parse(blocks[0])
    names = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    assert {"scale", "scheduler_address", "wait_for_workers"} <= names
    assert '"--cluster", cluster.scheduler_address' in blocks[0] and "bearing_as_sim.study" in blocks[0]
