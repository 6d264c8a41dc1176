"""Benchmark of the in-process distributed backend: `python -m bearing_as_sim.bench distributed`.

Times one default run (N = 7, T = 200 s, dt = 0.01 s; AS on the --graph, seed 0) with the distributed
backend (N Agents + World in lockstep, --rounds communication rounds per step) and with the centralized
backend (a single run, default fast eigen tracking), back to back in this process, and ends with one JSON
line {"distributed_s", "centralized_single_run_s", "ratio", ...}. Target: ratio <= 5; reported,
never asserted.
"""
from __future__ import annotations

import argparse
import json
import time

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.distributed.config import DistParams
from bearing_as_sim.cli import common as cli_common


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench distributed", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--graph", default="cycle", choices=["line", "cycle", "rbr", "complete"])
    p.add_argument("--method", default="as", choices=["as", "clf"])
    cli_common.add_horizon_arguments(p)
    p.add_argument("--rounds", type=int, default=None, help=f"rounds per step (default {DistParams().rounds})")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    from bearing_as_sim.engines import centralized
    from bearing_as_sim.engines import distributed as distributed_backend

    args = build_parser().parse_args(argv)
    params = cli_common.horizon_params(args)
    dist = DistParams() if args.rounds is None else DistParams(rounds=args.rounds)
    graph = make_graph(args.graph, params.n)
    print(f"one run: N = {params.n}, T = {params.duration:g} s, dt = {params.dt:g} s ({params.steps} steps), "
          f"{args.method} on {graph.name}, rounds = {dist.rounds}", flush=True)
    t0 = time.perf_counter()
    d = distributed_backend.simulate(graph, params, [args.seed], args.method, dist=dist)
    t_dist = time.perf_counter() - t0
    print(f"distributed (in-process, {params.n} agents): {t_dist:.2f} s "
          f"({1e6 * t_dist / params.steps:.0f} us/step)", flush=True)
    t0 = time.perf_counter()
    c = centralized.simulate(graph, params, [args.seed], args.method)
    t_cent = time.perf_counter() - t0
    print(f"centralized (single run):            {t_cent:.2f} s ({1e6 * t_cent / params.steps:.0f} us/step)")
    ratio = t_dist / t_cent
    print(f"ratio distributed / centralized = {ratio:.2f} (target <= 5)")
    print(f"final lambda4 {d['lambda4_final'][0]:.4g} vs {c['lambda4_final'][0]:.4g}, estimation error "
          f"{d['estimation_error_final'][0]:.4g} vs {c['estimation_error_final'][0]:.4g}")
    print(json.dumps({"distributed_s": round(t_dist, 3), "centralized_single_run_s": round(t_cent, 3),
                      "ratio": round(ratio, 3), "rounds": dist.rounds, "graph": graph.name,
                      "method": args.method, "steps": params.steps}))
    return 0
