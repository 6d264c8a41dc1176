"""A real Dask cluster on loopback: `dask scheduler` and two `dask worker` processes, started here as
separate processes; a small study and a small experiment (batched and distributed backends) through
`--cluster tcp://127.0.0.1:PORT` equal the local runs bit for bit; a worker of another version of the
project is refused with one line; a worker killed in the middle of a study (slow) changes nothing.
Every process is stopped (its whole process group) at teardown, whether the test passed or not."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
DASK = str(Path(sys.executable).with_name("dask"))
START_S = 90.0          # deadline for the scheduler and its workers to come up (a loaded 2-core machine)
BUSY_PROBE = """
import sys, time
from distributed import Client
with Client(sys.argv[1], timeout=60, set_as_default=False) as client:
    while True:
        ws = [a for a, w in client.scheduler_info()["workers"].items() if w.get("name") == sys.argv[2]]
        if ws and any(str(k).startswith("bearing-as-chunk") for k in client.processing(ws).get(ws[0], ())):
            break
        time.sleep(0.05)
"""


class LoopbackCluster:
    """A scheduler on 127.0.0.1 (port chosen by the OS, read from its scheduler file) and its workers."""

    def __init__(self, tmp: Path):
        self.tmp, self.procs, self.workers = tmp, [], {}
        self.tmp.mkdir(parents=True, exist_ok=True)
        info = tmp / "scheduler.json"
        self._start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(info)])
        deadline = time.monotonic() + START_S
        while not (info.exists() and info.stat().st_size > 0):
            self._alive_or_fail(deadline)
            time.sleep(0.1)
        self.address = json.loads(info.read_text())["address"]

    def _start(self, name, args, env=None):
        out = open(self.tmp / f"{name}.log", "wb")
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                env=env, cwd=ROOT, start_new_session=True)
        out.close()
        proc.name = name
        self.procs.append(proc)
        return proc

    def _alive_or_fail(self, deadline):
        for p in self.procs:
            if p.poll() is not None and p.name not in getattr(self, "killed", ()):
                pytest.fail(f"{p.name} exited ({p.returncode}): {self.log(p.name)}")
        if time.monotonic() > deadline:
            pytest.fail(f"the cluster did not come up within {START_S:g} s: " +
                        " | ".join(self.log(p.name) for p in self.procs))

    def log(self, name) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text(errors="replace")[-3000:] if path.exists() else ""

    def add_worker(self, name, env=None):
        self.workers[name] = self._start(name, [DASK, "worker", self.address, "--name", name, "--nthreads", "1",
                                                "--nworkers", "1", "--no-nanny", "--no-dashboard",
                                                "--local-directory", str(self.tmp / name)], env=env)

    def wait_for_workers(self, *names):
        """Until each worker's log says it registered with the scheduler. (No Dask client in the test's
        process: its threads would be forked with every later test's worker processes.)"""
        deadline = time.monotonic() + START_S
        while not all("Registered to:" in self.log(n) for n in names):
            self._alive_or_fail(deadline)
            time.sleep(0.1)

    def wait_until_busy(self, name, study, timeout):
        """Until worker `name` runs a chunk, asked of the scheduler by a probe process."""
        probe = subprocess.Popen([sys.executable, "-c", BUSY_PROBE, self.address, name], cwd=ROOT,
                                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True, start_new_session=True)
        probe.name = "probe"
        self.procs.append(probe)
        deadline = time.monotonic() + timeout
        while probe.poll() is None:
            assert study.poll() is None, "the study ended before a chunk ran on " + name
            assert time.monotonic() < deadline, f"no chunk on {name} within {timeout:g} s"
            time.sleep(0.05)
        assert probe.returncode == 0, probe.stderr.read()

    def kill(self, name):
        self.killed = getattr(self, "killed", set()) | {name}
        os.killpg(self.workers[name].pid, signal.SIGKILL)

    def close(self):
        """SIGKILL every process group (a worker holds no state worth a clean exit), then reap them."""
        for p in reversed(self.procs):
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for p in self.procs:
            p.wait(timeout=30)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = LoopbackCluster(tmp_path_factory.mktemp("dask"))
    try:
        for name in ("w0", "w1"):
            c.add_worker(name)
        c.wait_for_workers("w0", "w1")
        yield c
    finally:
        c.close()


def local(module, *argv):
    """The local run, here in the test's process (its imports and compiled kernels are loaded once)."""
    import importlib

    from bearing_as_sim.cli.common import run_cli
    assert run_cli(importlib.import_module(f"bearing_as_sim.cli.{module}").main, [str(a) for a in argv]) == 0


def cli(module, *argv, timeout=600):
    return subprocess.run([sys.executable, "-m", module, *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def study_cells(out: Path):
    return json.loads((out / "study.json").read_text())["cells"]


def assert_same_npz(a: Path, b: Path):
    x, y = np.load(a), np.load(b)
    assert sorted(x.files) == sorted(y.files)
    for key in x.files:
        assert np.array_equal(x[key], y[key], equal_nan=True), key


STUDY = ("--graphs", "cycle,rbr", "--runs", "3", "--duration", "0.3", "--dts", "0.01", "--tasks", "oriented,yaw-free",
         "--profiles", "realistic", "--no-progress", "--no-figures")


# in make test-slow (34 s): the experiment's equality below checks the same path in make test
@pytest.mark.slow
def test_study_on_the_cluster_equals_the_local_study(cluster, tmp_path):
    local("study", *STUDY, "--workers", "1", "--out", tmp_path / "local")
    remote = cli("bearing_as_sim.study", *STUDY, "--cluster", cluster.address, "--out", tmp_path / "remote")
    assert remote.returncode == 0, remote.stderr
    assert study_cells(tmp_path / "remote") == study_cells(tmp_path / "local")


EXPERIMENT = ("--graphs", "line,rbr", "--runs", "3", "--duration", "0.3", "--no-figures")


# the distributed backend goes through the same chunks and the same cluster code as the centralized one: its
# equality is in make test-slow (make test's time)
BACKENDS = {"centralized": (), "distributed": ("--graphs", "rbr", "--methods", "as", "--duration", "0.2",
                                                "--backend-option", "rounds=2")}


@pytest.mark.parametrize("backend", [pytest.param("centralized"),
                                     pytest.param("distributed", marks=pytest.mark.slow)])
def test_experiment_on_the_cluster_equals_the_local_one(cluster, tmp_path, backend):
    argv = (*EXPERIMENT, "--backend", backend, *BACKENDS[backend])
    runs = {w: tmp_path / f"{backend}-{w}" for w in ("local", "remote")}
    local("experiment", *argv, "--workers", "1", "--no-progress", "--out", runs["local"])
    r = cli("bearing_as_sim.experiment", *argv, "--cluster", cluster.address, "--out", runs["remote"])
    assert r.returncode == 0, r.stderr
    assert "chunks 2/2, runs " in r.stderr      # the cluster's progress, in the usual bar
    summary = [json.loads((runs[w] / "summary.json").read_text())["results"] for w in ("local", "remote")]
    assert summary[0] == summary[1], backend
    assert_same_npz(runs["local"] / "timeseries.npz", runs["remote"] / "timeseries.npz")


def test_workers_of_another_version_are_refused_in_one_line(cluster, tmp_path):
    """A third worker whose copy of the project differs by one comment: the line names both versions (the
    worker is killed again at the end)."""
    other = tmp_path / "other"
    for pkg in ("bearing_as_agent", "bearing_as_sim"):
        shutil.copytree(ROOT / "ros_ws" / "src" / pkg / pkg, other / pkg,
                        ignore=shutil.ignore_patterns("__pycache__"))
    with open(other / "bearing_as_sim" / "engines" / "centralized.py", "a") as fh:
        fh.write("# another version\n")
    cluster.add_worker("old", env=dict(os.environ, PYTHONPATH=str(other)))
    try:
        cluster.wait_for_workers("old")
        r = cli("bearing_as_sim.study", *STUDY, "--cluster", cluster.address, "--out", tmp_path / "s")
    finally:
        cluster.kill("old")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    from bearing_as_sim.cli.cluster import project_version
    own = project_version()
    head = f"error: --cluster {cluster.address}: workers run another version of the project: "
    assert r.stderr.startswith(head) and r.stderr.endswith(f"; this machine runs {own}\n"), r.stderr
    theirs = r.stderr[len(head):].split("; this machine")[0]
    assert " runs " in theirs and own not in theirs and "numpy " in theirs
    assert not (tmp_path / "s").exists()


FAILING = """
import sys
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import backends, cluster
from bearing_as_sim.cli.common import run_cli


def main(argv):
    def simulate(graph, params, seeds, method, record_every=None, progress=None, **options):
        raise MemoryError("no memory left")   # (a nested function: pickled by value, the workers need no module)
    with cluster.connect(sys.argv[1]) as cl:
        backend = cl.bind(backends.Backend("failing", simulate, None, frozenset()))
        backend.simulate(make_graph("cycle", 7), Params(duration=0.1, u_max=1.0), [4, 5, 6, 7], "as")


sys.exit(run_cli(main, []))
"""


def test_a_chunk_that_fails_twice_stops_with_one_line(cluster):
    r = subprocess.run([sys.executable, "-c", FAILING, cluster.address], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"error: chunk failed twice on the cluster {cluster.address}: cell (duration=0.1 "
                               f"u_max=1.0; graphs cycle; methods as), seeds "), r.stderr
    assert r.stderr.rstrip().endswith("MemoryError: no memory left") and ("seeds 4-5" in r.stderr or
                                                                           "seeds 6-7" in r.stderr)


@pytest.mark.slow
def test_a_worker_killed_mid_study_changes_nothing(tmp_path):
    """SIGKILL one of the two workers while it runs a chunk: the chunk is run again on the
    other worker and the study equals the local one."""
    argv = ("--graphs", "cycle,rbr", "--runs", "4", "--duration", "4", "--dts", "0.01", "--tasks", "oriented",
            "--profiles", "paper,realistic", "--no-progress", "--no-figures")
    local("study", *argv, "--workers", "1", "--out", tmp_path / "local")
    c = LoopbackCluster(tmp_path / "dask")
    try:
        for name in ("w0", "w1"):
            c.add_worker(name)
        c.wait_for_workers("w0", "w1")
        study = subprocess.Popen([sys.executable, "-m", "bearing_as_sim.study", *argv, "--cluster", c.address,
                                  "--out", str(tmp_path / "remote")], cwd=ROOT, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, start_new_session=True)
        study.name = "study"
        c.procs.append(study)
        c.wait_until_busy("w1", study, timeout=300)   # the first chunk on w1 (the study's first cell)
        c.kill("w1")
        out, err = study.communicate(timeout=300)
        assert "Registered to:" in c.log("w0") and c.workers["w1"].poll() is not None   # w0 alone finished it
    finally:
        c.close()
    assert study.returncode == 0, err
    assert study_cells(tmp_path / "remote") == study_cells(tmp_path / "local")
