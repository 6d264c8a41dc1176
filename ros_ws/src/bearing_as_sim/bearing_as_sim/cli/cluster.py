"""`--cluster ADDRESS` of the study and the experiment: their runs on a Dask cluster (docs/performance.md,
"On a cluster").

ADDRESS is a running Dask scheduler, `tcp://host:port`, or `local:W`, a LocalCluster of W worker processes
on this machine. The work goes out in chunks: a chunk is a range of seed indices of every job of a call,
so for the batched backend one chunk is one batch of the centralized engine (`centralized.simulate_runs`),
for the per-job backends one call of the backend's `simulate` on those seeds. A run's numbers do not depend
on its batch (engines/centralized.py, `prepare`), so the result is the local one bit for bit, whatever the
workers and the chunking.

Chunk size: one chunk per worker thread (and at most one per seed). The step of a batch costs about
c0 + c1 R (R runs; c0 of the order of 30 c1, docs/performance.md), so a worker does its share fastest as one
batch, and a chunk then takes T/dt steps of at least c0: seconds at the studies' horizons, never
milliseconds. Equal chunks of the same jobs finish together, so a study's cells leave no worker idle.

Failures: a chunk whose worker dies is run again on another worker; one that fails twice (an exception
twice: Dask's retries=1; or two dead workers: the scheduler's allowed-failures set to 1) stops the call
with one line naming the cell and the seed range. Every chunk checks that its worker runs this machine's
version of the project (code and numerical libraries), and so does `connect` for the workers it finds.
A worker sends back the engine's result dict of its runs: the summary metrics, the recorded series (at
the record interval) and the final positions, never whole trajectories; its progress (steps done) comes
as Dask events (`Worker.log_event`) into the caller's progress callback, with "chunks i/n, runs j/R".
"""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import hashlib
import importlib
import os
import queue
import re
from typing import Callable, Iterator

import numpy as np

from bearing_as_sim.cli.common import CliError, CliFault

CONNECT_TIMEOUT_S = 10.0   # default wait for the scheduler to answer and for its first worker
MAX_FAILURES = 1           # worker deaths a chunk survives (the scheduler's allowed-failures)
RETRIES = 1                # exceptions a chunk survives (Dask's retries)
_TCP = re.compile(r"^tcp://(?P<host>[A-Za-z0-9.\-]+|\[[0-9A-Fa-f:.]+\]):(?P<port>[0-9]{1,5})$")
_LOCAL = re.compile(r"^local:(?P<w>[+-]?[0-9]+)$")
INSTALL = "pip install -c requirements/constraints.txt dask distributed"


# ---------------------------------------------------------------------------------------------- address
def add_arguments(parser) -> None:
    """--cluster and --cluster-timeout (the study's and the experiment's)."""
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run on a Dask cluster: tcp://HOST:PORT (a running scheduler) or local:W (W worker "
                             "processes here); the workers' threads replace --workers, results are identical")
    parser.add_argument("--cluster-timeout", dest="cluster_timeout", type=float, default=None, metavar="S",
                        help=f"wait at most S seconds for the scheduler and its first worker "
                             f"(default: {CONNECT_TIMEOUT_S:g})")


def options(args) -> dict:
    """The checked cluster options of parsed arguments (a Namespace or a dict of dests)."""
    get = args.get if isinstance(args, dict) else lambda k: getattr(args, k, None)
    address, timeout = get("cluster"), get("cluster_timeout")
    timeout = CONNECT_TIMEOUT_S if timeout is None else float(timeout)
    if not (timeout > 0 and np.isfinite(timeout)):
        raise CliError(f"--cluster-timeout must be a positive number of seconds, got {timeout:g}")
    if address is not None:
        parse_address(str(address))
    return {"cluster": None if address is None else str(address), "cluster_timeout": timeout}


def parse_address(text: str) -> tuple[str, object]:
    """ADDRESS -> ("tcp", "tcp://host:port") or ("local", W); one-line error for anything else."""
    m = _TCP.match(text)
    if m and 0 < int(m["port"]) < 65536:
        return "tcp", text
    m = _LOCAL.match(text)
    if m:
        w = int(m["w"])
        if w < 1:
            raise CliError(f"--cluster {text}: a LocalCluster needs at least 1 worker (local:W, W >= 1)")
        return "local", w
    raise CliError(f"--cluster {text!r} is not an address: give tcp://HOST:PORT (a Dask scheduler) or "
                   f"local:W (W worker processes on this machine)")


def project_version() -> str:
    """This process's version of the project: the package version, a digest of both packages' Python
    code, and the versions of the numerical libraries the results depend on."""
    import bearing_as_agent
    import bearing_as_sim
    digest = hashlib.sha256()
    for pkg in (bearing_as_agent, bearing_as_sim):
        root = os.path.dirname(os.path.abspath(pkg.__file__))
        files = sorted(os.path.relpath(os.path.join(d, f), root) for d, dirs, names in os.walk(root)
                       for f in names if f.endswith(".py") and "__pycache__" not in d)
        for rel in files:
            digest.update(f"{pkg.__name__}/{rel}\0".encode())
            with open(os.path.join(root, rel), "rb") as fh:
                digest.update(fh.read())
    from importlib.metadata import PackageNotFoundError, version   # (no import of numba just for this)
    libs = []
    for name in ("numpy", "scipy", "numba"):
        try:
            libs.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            libs.append(f"{name} none")
    try:
        pkg_version = version("bearing_as_sim")
    except PackageNotFoundError:   # not installed as a distribution: the code digest still identifies it
        pkg_version = "0"
    return f"{pkg_version}+{digest.hexdigest()[:12]} ({', '.join(libs)})"


_VERSION: str | None = None


def _own_version() -> str:
    global _VERSION
    if _VERSION is None:
        _VERSION = project_version()
    return _VERSION


class VersionMismatch(RuntimeError):
    pass


def _check_version(expected: str) -> None:
    got = _own_version()
    if got != expected:
        raise VersionMismatch(f"worker runs bearing-as {got}, the client {expected}")


# ---------------------------------------------------------------------------------------------- chunks
@dataclasses.dataclass(frozen=True)
class Chunk:
    """Seed indices [lo, hi) of every job of one call."""
    index: int
    lo: int
    hi: int


def chunks(seeds_per_job: int, workers: int) -> list[Chunk]:
    """One contiguous range of seed indices per worker thread (at most one per seed), sizes within 1."""
    n = max(1, min(int(workers), int(seeds_per_job)))
    edges = np.linspace(0, seeds_per_job, n + 1).round().astype(int)
    return [Chunk(c, int(edges[c]), int(edges[c + 1])) for c in range(n)]


def chunk_runs(runs, chunk: Chunk) -> list[int]:
    """Indices into `runs` ((job, seed index) pairs, centralized.prepare) of the chunk's runs."""
    return [q for q, (_, r) in enumerate(runs) if chunk.lo <= r < chunk.hi]


def _report(topic: str | None, index: int) -> Callable | None:
    """Progress of a chunk on its worker: the steps it has done, as Dask events of `topic`."""
    if topic is None:
        return None
    from distributed import get_worker
    worker, done = get_worker(), [0]

    def report(k):
        done[0] += k
        worker.log_event(topic, [index, done[0]])
    return report


def warm_up_worker(engine: str) -> None:
    """On a worker, before the first chunk: the batched engine (module name) imported, its kernels loaded."""
    importlib.import_module(engine).warm_up()


def run_batch_chunk(version, topic, index, engine, jobs, runs, params, record_every, exact, options) -> dict:
    """On a worker: the runs of one chunk as one batch of the batched engine (module name; the centralized
    engine's prepare / simulate_runs / merge / split_results)."""
    _check_version(version)
    eng = importlib.import_module(engine)
    if options.get("compiled") is not False:
        eng.warm_up(jobs, params, options)
    return eng.simulate_runs(jobs, runs, params, record_every, exact, _report(topic, index), options)


def run_job_chunk(version, topic, index, simulate, graph, params, seeds, method, record_every, options) -> dict:
    """On a worker: one backend `simulate` call on the chunk's seeds (per-job backends)."""
    _check_version(version)
    res = simulate(graph, params, seeds, method, record_every=record_every, progress=_report(topic, index),
                   **options)
    return {k: np.asarray(v) for k, v in res.items()}


# ---------------------------------------------------------------------------------------------- cluster
def _describe(params, jobs) -> str:
    """The cell of a call, for an error line: the parameters that differ from the defaults, the graphs,
    methods and cameras of its jobs."""
    from bearing_as_agent.core.params import Params
    base, own = Params().to_dict(), params.to_dict()
    fields = [f"{k}={v}" for k, v in own.items() if base.get(k) != v]
    graphs = ",".join(dict.fromkeys(j.graph.name for j in jobs))
    methods = ",".join(dict.fromkeys(j.method for j in jobs))
    sensors = [(float(c.fov), float(c.sensing_range)) if hasattr(c, "fov") else tuple(c)
               for c in (j.sensor for j in jobs) if c is not None]   # a Camera, or (fov, sensing_range)
    cams = ("; cameras " + ",".join(f"{f:g}/{r:g}" for f, r in dict.fromkeys(sensors))) if sensors else ""
    return f"cell ({' '.join(fields) or 'default parameters'}; graphs {graphs}; methods {methods}{cams})"


_JobView = collections.namedtuple("_JobView", "graph method seeds sensor")   # a per-job call, for the lines


def _seed_range(jobs, chunk: Chunk) -> str:
    seeds = [j.seeds[chunk.lo:chunk.hi] for j in jobs]
    s = seeds[0]
    if all(x == s for x in seeds) and s == list(range(s[0], s[0] + len(s))):
        return f"seeds {s[0]}-{s[-1]}"
    return f"seed indices {chunk.lo}-{chunk.hi - 1}"


class Cluster:
    """A connected Dask client and how calls of the engines go out to it (`bind`)."""

    def __init__(self, client, address: str):
        self.client, self.address = client, address
        self.version = _own_version()
        self._calls = 0

    def threads(self) -> int:
        return max(1, sum(w["nthreads"] for w in self.client.scheduler_info()["workers"].values()))

    def bind(self, backend):
        """The backend (cli.backends.Backend) with its simulate / simulate_many run on the cluster."""
        engine = backend.simulate
        many = None
        if backend.simulate_many is not None:
            many = functools.partial(self.simulate_many, backend.simulate_many.__module__)
            self.client.run(warm_up_worker, backend.simulate_many.__module__)   # before the clock of a chunk

        def simulate(graph, params, seeds, method, record_every=None, progress=None, workers=1, **options):
            return self.simulate(engine, graph, params, seeds, method, record_every, progress, **options)
        return dataclasses.replace(backend, simulate=simulate, simulate_many=many)

    def simulate_many(self, engine, jobs, params, record_every=None, exact=False, progress=None, workers=1,
                      **options) -> list[dict]:
        """The batched engine's simulate_many (engine: its module's name) on the cluster: one batch per
        chunk, merged in run order."""
        centralized = importlib.import_module(engine)
        jobs, runs, record_every, options = centralized.prepare(jobs, params, record_every, options)
        parts = chunks(max(len(j.seeds) for j in jobs), self.threads())
        index = [chunk_runs(runs, c) for c in parts]
        results = self._run(
            parts, [len(ix) for ix in index], params.steps, progress, _describe(params, jobs),
            lambda topic, c: (run_batch_chunk, topic, c.index, engine, jobs, [runs[q] for q in index[c.index]], params,
                              record_every, exact, options),
            lambda c: _seed_range(jobs, c))
        return centralized.split_results(jobs, runs, centralized.merge(index, results, len(runs)))

    def simulate(self, engine, graph, params, seeds, method, record_every=None, progress=None, **options):
        """A per-job backend's simulate on the cluster: the seeds in chunks, concatenated in seed order."""
        seeds = [int(s) for s in seeds]
        parts = chunks(len(seeds), self.threads())
        job = [_JobView(graph, method, seeds, None)]
        results = self._run(
            parts, [c.hi - c.lo for c in parts], params.steps, progress, _describe(params, job),
            lambda topic, c: (run_job_chunk, topic, c.index, engine, graph, params, seeds[c.lo:c.hi], method,
                              record_every, options),
            lambda c: _seed_range(job, c), per_run=True)
        return {k: (results[0][k] if k == "t" else np.concatenate([r[k] for r in results])) for k in results[0]}

    def _run(self, parts, sizes, steps, progress, cell, task, seed_range, per_run=False) -> list:
        """Submit one task per chunk, feed progress until all are done, return their results in order.
        progress(k, note): k steps of the whole call (as the engines report them), note "chunks i/n, runs j/R".
        per_run: the chunk's engine reports the steps of each of its runs (per-job backends)."""
        self._calls += 1
        topic = None if progress is None else f"bearing-as-progress-{id(self)}-{self._calls}"
        events: queue.Queue = queue.Queue()
        total = sum(sizes)
        if topic is not None:
            self.client.subscribe_topic(topic, lambda ev: events.put(("steps",) + tuple(ev[1])))
        futs = []
        for c in parts:
            fn, *args = task(topic, c)
            fut = self.client.submit(fn, self.version, *args, pure=False, retries=RETRIES,
                                     key=f"bearing-as-chunk-{id(self)}-{self._calls}-{c.index}")
            fut.add_done_callback(lambda f, i=c.index: events.put(("done", i, None)))
            futs.append(fut)
        best = [0.0] * len(parts)          # steps reported by each chunk (a rerun counts from its best)
        done: set[int] = set()
        try:
            while len(done) < len(parts):
                try:
                    kind, i, value = events.get(timeout=1.0)
                except queue.Empty:
                    continue
                if kind == "steps":
                    value = value / sizes[i] if per_run else value
                    gain = max(0.0, float(value) - best[i])
                    best[i] = max(best[i], float(value))
                    if progress is not None and gain > 0:
                        progress(gain * sizes[i] / total, _note(done, parts, sizes, total))
                    continue
                if i in done:
                    continue
                fut = futs[i]
                if fut.status != "finished":
                    exc = fut.exception() if fut.status == "error" else fut.status
                    raise CliFault(f"chunk failed twice on the cluster {self.address}: {cell}, "
                                   f"{seed_range(parts[i])}: {type(exc).__name__}: {exc}")
                done.add(i)
                if progress is not None:
                    progress(max(0.0, steps - best[i]) * sizes[i] / total, _note(done, parts, sizes, total))
                    best[i] = steps
            return [f.result() for f in futs]
        finally:
            self.client.cancel([f for f in futs if not f.done()])
            if topic is not None:
                self.client.unsubscribe_topic(topic)


def _note(done, parts, sizes, total) -> str:
    return f"chunks {len(done)}/{len(parts)}, runs {sum(sizes[i] for i in done)}/{total}"


def _limit_failures(n: int):
    """A function for the scheduler (pickled by value: the scheduler need not have the project)."""
    def limit(dask_scheduler=None):
        dask_scheduler.allowed_failures = n
    return limit


@contextlib.contextmanager
def connect(address: str | None, timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Cluster | None]:
    """The cluster at `address` (None: no cluster, yields None) with at least one worker of this machine's
    version; closed (a LocalCluster shut down) on exit. One-line errors for every failure to connect."""
    if address is None:
        yield None
        return
    kind, value = parse_address(address)
    try:
        import dask
        import distributed
    except ImportError:
        raise CliError(f"--cluster needs Dask: {INSTALL}") from None
    local = client = None
    try:
        if kind == "local":
            import logging
            try:
                with dask.config.set({"distributed.scheduler.allowed-failures": MAX_FAILURES}):
                    local = distributed.LocalCluster(n_workers=value, threads_per_worker=1, processes=True,
                                                     dashboard_address=None, silence_logs=logging.CRITICAL)
            except Exception as exc:  # noqa: BLE001 - whatever stopped it, one line
                raise CliFault(f"--cluster {address}: the LocalCluster did not start: {exc}") from None
            client = distributed.Client(local, set_as_default=False)
        else:
            try:
                client = distributed.Client(value, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError):
                raise CliError(f"--cluster {address}: no Dask scheduler answered within {timeout:g} s") from None
            client.run_on_scheduler(_limit_failures(MAX_FAILURES))
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise CliError(f"--cluster {address}: the scheduler has no worker after {timeout:g} s") from None
        own = _own_version()
        theirs = client.run(project_version, on_error="return")
        bad = {addr: v if isinstance(v, str) else f"no bearing-as ({type(v).__name__}: {v})"
               for addr, v in theirs.items() if v != own}
        if bad:
            listed = "; ".join(f"{addr} runs {v}" for addr, v in sorted(bad.items()))
            raise CliError(f"--cluster {address}: workers run another version of the project: {listed}; "
                           f"this machine runs {own}")
        yield Cluster(client, address)
    finally:
        if client is not None:
            client.close()
        if local is not None:
            local.close()
