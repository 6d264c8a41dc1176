"""Benchmark of the experiment: `python -m bearing_as_sim.bench experiment [--duration T] [--runs R]`.

Times (1) the full default experiment, graphs x runs x {AS, CLF-only} batched as the experiment CLI runs
it (default 3 x 50 x 2, T = 200 s, dt = 0.01 s: one batch of every job via simulate_many, split over
--workers processes), and (2) the same work one run at a time, measured on the
graphs of --one-graphs (default: one graph's worth, cycle: every run of both methods, one call per run)
and scaled to the whole experiment by the ratio of work (run-steps). Prints both and ends with one JSON
line {"experiment_s", "one_at_a_time_s", "speedup", "peak_memory_mb", ...}. Targets: experiment
<= 60 s, speedup >= 10, peak memory < 2 GB; reported, never asserted.
`--phases`: then one more single run per method (first --one-graphs graph, first seed) with the time per phase
of the step (bench/phases.py: measure, rates, spectrum, nominal input, saturate, CBF, record, integrate), so
that the cost of a new feature shows at once; `--skip-batched` leaves out (1).
"""
from __future__ import annotations

import argparse
import json
import resource
import sys
import time

from bearing_as_sim.cli import backends
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError


def peak_memory_mb() -> float:
    """Peak resident memory of this process plus its (waited-for) children; ru_maxrss is in KiB on Linux."""
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (self_kb + child_kb) / 1024.0


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench experiment", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--graphs", default="line,cycle,rbr", help="graphs of the full experiment")
    p.add_argument("--runs", type=int, default=50, help="runs per graph and method")
    cli_common.add_horizon_arguments(p)
    p.add_argument("--one-graphs", dest="one_graphs", default="cycle",
                   help="graphs whose runs are also timed one at a time (comma-separated)")
    p.add_argument("--one-runs", dest="one_runs", type=int, default=None,
                   help="runs per method timed one at a time (default: all --runs)")
    p.add_argument("--record-dt", dest="record_dt", type=float, default=0.1, help="recording interval [s]")
    p.add_argument("--backend", default="centralized", choices=sorted(backends.BACKENDS))
    p.add_argument("--workers", type=int, default=None, help="processes for the batched experiment "
                                                              "(default: min(2, CPUs), as the experiment)")
    p.add_argument("--phases", action="store_true", help="also print the time per phase of a single run's step")
    p.add_argument("--skip-batched", dest="skip_batched", action="store_true",
                   help="time only the single runs (and --phases)")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    import os

    args = build_parser().parse_args(argv)
    params = cli_common.horizon_params(args)
    if args.runs < 1:
        raise CliError(f"--runs must be at least 1, got {args.runs}")
    one_runs = args.runs if args.one_runs is None else args.one_runs
    if not 1 <= one_runs <= args.runs:
        raise CliError(f"--one-runs must be in 1..{args.runs}, got {one_runs}")
    graphs = cli_common.build_graphs([s.strip() for s in args.graphs.split(",")], params.n, None)
    one_graphs = cli_common.build_graphs([s.strip() for s in args.one_graphs.split(",")], params.n, None)
    backend = backends.load(args.backend)
    simulate, many = backend.simulate, backend.simulate_many
    workers = min(2, os.cpu_count() or 1) if args.workers is None else args.workers
    if workers < 1:
        raise CliError(f"--workers must be at least 1, got {workers}")
    rec = backends.record_every_for(params, args.record_dt)
    seeds = [params.seed + r for r in range(args.runs)]
    methods = ("as", "clf")
    print(f"bench experiment: {len(graphs)} graphs x {args.runs} runs x {len(methods)} methods, "
          f"T = {params.duration:g} s, dt = {params.dt:g} s ({params.steps} steps), backend {args.backend}, "
          f"{workers} worker(s), load average {os.getloadavg()[0]:.2f}",
          flush=True)

    t0 = time.perf_counter()
    if args.skip_batched:
        pass
    elif many is not None:
        many([(g, m, seeds) for g in graphs for m in methods], params, record_every=rec, workers=workers)
    else:  # a backend without simulate_many: job by job, as the experiment CLI does then
        for g in graphs:
            for m in methods:
                t1 = time.perf_counter()
                simulate(g, params, seeds, m, record_every=rec)
                print(f"  batched {g.name:<6} {m:<3} {args.runs} runs: {time.perf_counter() - t1:8.2f} s",
                      flush=True)
    experiment_s = float("nan") if args.skip_batched else time.perf_counter() - t0
    print(f"full experiment (batched): {experiment_s:.2f} s", flush=True)

    t0 = time.perf_counter()
    for g in one_graphs:
        for m in methods:
            t1 = time.perf_counter()
            for s in seeds[:one_runs]:
                simulate(g, params, [s], m, record_every=rec)
            print(f"  one at a time {g.name:<6} {m:<3} {one_runs} runs: {time.perf_counter() - t1:8.2f} s",
                  flush=True)
    measured = time.perf_counter() - t0
    # Scale by run-steps: the experiment does len(graphs) * runs runs per method, we timed
    # len(one_graphs) * one_runs of them.
    scale = (len(graphs) * args.runs) / (len(one_graphs) * one_runs)
    one_s = measured * scale
    print(f"one run at a time: {measured:.2f} s measured for {len(one_graphs)} graph(s) x {one_runs} runs x "
          f"{len(methods)} methods, x{scale:g} -> {one_s:.2f} s for the full experiment", flush=True)
    speedup = one_s / experiment_s if experiment_s > 0 else float("inf")   # nan with --skip-batched
    mem = peak_memory_mb()
    phase_tables = {}
    if args.phases and args.backend == "centralized":
        from bearing_as_sim.bench import phases
        for m in methods:
            with phases.timing(phases.ENGINE_PHASES) as table:
                simulate(one_graphs[0], params, seeds[:1], m, record_every=rec)
            print("\n".join(phases.report(table, phases.ENGINE_PHASES, params.steps,
                                           f"single run, {one_graphs[0].name} {m}")), flush=True)
            phase_tables[m] = phases.per_step_us(table, params.steps)
    elif args.phases:
        from bearing_as_sim.bench import phases
        with phases.timing(phases.AGENT_PHASES) as table:
            simulate(one_graphs[0], params, seeds[:1], "as", record_every=rec)
        print("\n".join(phases.report(table, phases.AGENT_PHASES, params.steps,
                                       f"single run, {one_graphs[0].name} as, distributed")), flush=True)
        phase_tables["as"] = phases.per_step_us(table, params.steps)
    print(f"speedup {speedup:.1f}x, peak memory {mem:.0f} MB (targets: experiment <= 60 s, speedup >= 10, "
          f"memory < 2048 MB)")
    batched = not args.skip_batched
    print(json.dumps({"experiment_s": round(experiment_s, 3) if batched else None, "one_at_a_time_s": round(one_s, 3),
                      "speedup": float(f"{speedup:.4g}") if batched else None, "peak_memory_mb": round(mem, 1),
                      "one_at_a_time_measured_s": round(measured, 3), "scale": scale,
                      "graphs": len(graphs), "runs": args.runs, "duration": params.duration, "dt": params.dt,
                      "workers": workers, "load_average_1min": round(os.getloadavg()[0], 2),
                      **({"phases_us_per_step": phase_tables} if phase_tables else {})}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
