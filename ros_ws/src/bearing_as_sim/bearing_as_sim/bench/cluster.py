"""Benchmark of `--cluster`: `python -m bearing_as_sim.bench cluster [--workers W] [--runs R] [--duration T]`.

On this machine: the experiment's job list (3 graphs x AS, CLF-only x R runs, records every 0.1 s) through
`centralized.simulate_many(..., workers=W)` (forked processes, what `--workers W` does) and through a
LocalCluster of W worker processes (`--cluster local:W`), alternated `--repeat` times so that both see the
same load; the results must be identical (checked). Also: the LocalCluster's start-up (start, first worker,
version check), the overhead per chunk (median wall time of a one-step call, whose chunks compute next to
nothing: its wall time less that of one chunk's runs computed here: submission, scheduling, transfer
and the merge) and the size of a chunk's result (the call's
result over its chunks).
Ends with one JSON line {"workers", "runs", "duration", "local_s", "cluster_s", "ratio", "startup_s",
"chunk_overhead_s", "chunk_result_kb"}. Target: ratio (cluster / local) at most 1.1; reported, never asserted.
"""
from __future__ import annotations

import argparse
import json
import pickle
import statistics
import time

import numpy as np

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import backends
from bearing_as_sim.cli import cluster as CL
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError
from bearing_as_sim.engines import centralized


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench cluster", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, default=2, help="W: processes of both (default 2)")
    p.add_argument("--runs", type=int, default=50, help="runs per graph and method (default 50)")
    p.add_argument("--duration", type=float, default=20.0, help="horizon T [s] (default 20, dt = 0.01)")
    p.add_argument("--repeat", type=int, default=2, help="alternated measurements of each (default 2)")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    a = build_parser().parse_args(argv)
    if a.workers < 1 or a.runs < 1 or a.repeat < 1 or not a.duration > 0:
        raise CliError("--workers, --runs and --repeat must be at least 1, --duration positive")
    P = Params(duration=a.duration)
    jobs = [(make_graph(g, P.n), m, list(range(a.runs))) for g in ("line", "cycle", "rbr") for m in ("as", "clf")]
    record_every = max(1, int(round(0.1 / P.dt)))
    centralized.simulate_many(jobs[:1], Params(duration=P.dt))     # numba's kernels loaded before timing
    t0 = time.perf_counter()
    with CL.connect(f"local:{a.workers}") as cl:
        many = cl.bind(backends.load("centralized")).simulate_many   # (loads the workers' kernels)
        startup = time.perf_counter() - t0
        local_s, cluster_s = [], []
        for _ in range(a.repeat):
            t = time.perf_counter()
            ref = centralized.simulate_many(jobs, P, record_every=record_every, workers=a.workers)
            local_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            out = many(jobs, P, record_every=record_every)
            cluster_s.append(time.perf_counter() - t)
            for x, y in zip(ref, out):
                if any(not np.array_equal(x[k], y[k], equal_nan=True) for k in x):
                    raise RuntimeError("the cluster's result differs from the local one")
        one_step = Params(duration=P.dt)
        part = CL.chunks(a.runs, a.workers)[0]
        own = [(g, m, s[part.lo:part.hi]) for g, m, s in jobs]   # one chunk's runs, computed here
        walls = []
        for _ in range(10):
            t = time.perf_counter()
            many(jobs, one_step, record_every=1)
            t1 = time.perf_counter()
            centralized.simulate_many(own, one_step, record_every=1)
            walls.append((t1 - t) - (time.perf_counter() - t1))
    chunks = len(CL.chunks(a.runs, a.workers))
    res = {"workers": a.workers, "runs": a.runs, "duration": a.duration,
           "local_s": round(min(local_s), 2), "cluster_s": round(min(cluster_s), 2),
           "ratio": round(min(cluster_s) / min(local_s), 3), "startup_s": round(startup, 2),
           "chunk_overhead_s": round(statistics.median(walls), 3),
           "chunk_result_kb": round(len(pickle.dumps(out)) / chunks / 1024, 1)}
    print(f"--workers {a.workers}: {', '.join(f'{x:.2f}' for x in local_s)} s;  --cluster local:{a.workers}: "
          f"{', '.join(f'{x:.2f}' for x in cluster_s)} s (ratio {res['ratio']:.3f}, start-up "
          f"{res['startup_s']:.2f} s);  one-step call (overhead per chunk): {res['chunk_overhead_s']:.3f} s; "
          f"a chunk's result: {res['chunk_result_kb']:.0f} kB")
    print(json.dumps(res))
    return 0

