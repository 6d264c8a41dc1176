"""The paper's experiment (Section V): `python -m bearing_as_sim.experiment --graphs line,cycle,rbr --runs 50`.

For every graph, AS and CLF-only are run from the same seeds (run r uses seed s + r for every graph and
method). Writes, into --out:
  summary.json     {"schema": 1, "provenance", "config", "results": {GRAPH: {"as": M, "clf": M}}}
  GRAPH.png        the paper's five panels, AS vs CLF-only
  timeseries.npz   per-run series, keys GRAPH/METHOD/SERIES (e.g. line/as/lambda4), plus GRAPH/METHOD/t
With --dt-study h1,h2,... the experiment is repeated at each step and dt_study.json / dt_study.png are written
instead. Outputs are staged in a hidden folder and renamed into place at the end, summary.json (or
dt_study.json) last, so a failed run leaves no partial output that could be taken for a result.
"""
from __future__ import annotations

import os
import time
from typing import Callable, Sequence

import numpy as np

from bearing_as_agent.core.params import METHODS, Params
from bearing_as_sim.cli import backends, cluster
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.backends import BACKENDS
from bearing_as_sim.cli.common import CliError, comma_list, progress_bar
from bearing_as_sim.cli.provenance import provenance
from bearing_as_sim.cli.report import format_dt_table, format_paired, format_table
from bearing_as_sim.cli.results_io import Staging, save_timeseries, write_json
from bearing_as_sim.cli.stats import stat, summarize_all

SCHEMA = 1
# The experiment's public names (the backend table, the statistic and the tables are reachable from here too)
__all__ = ["BACKENDS", "SCHEMA", "build_parser", "dt_study", "experiment", "format_dt_table", "format_paired",
           "format_table", "main", "make_config", "parse_experiment_args", "stat"]


# ------------------------------------------------------------------------------------------ parser
def build_parser():
    parser = cli_common.make_parser(
        "python -m bearing_as_sim.experiment",
        "Run AS and CLF-only on each graph from the same seeds; write summary.json, GRAPH.png and "
        "timeseries.npz (or, with --dt-study, dt_study.json and dt_study.png) into --out.")
    g = parser.add_argument_group("experiment")
    g.add_argument("--runs", type=int, default=None, help="runs per graph and method (default: 50)")
    g.add_argument("--out", default=None, help="output folder (default: results/experiment)")
    g.add_argument("--backend", default=None, choices=sorted(BACKENDS),
                   help="simulator: centralized (exact global quantities, batched) or distributed "
                        "(in-process network of agents) (default: centralized)")
    g.add_argument("--backend-option", dest="backend_option", action="append", default=None,
                   metavar="KEY=VALUE", help="extra keyword passed to the backend's simulate (repeatable; "
                                             "VALUE parsed as YAML, e.g. rounds=5)")
    g.add_argument("--exact", action="store_const", const=True, default=None,
                   help="centralized backend: exact eigendecomposition at every step (slow reference path)")
    g.add_argument("--record-dt", dest="record_dt", type=float, default=None,
                   help="recording interval of the time series [s] (default: 0.1)")
    g.add_argument("--dt-study", dest="dt_study", default=None, metavar="H1,H2,...",
                   help="repeat the experiment at each step (e.g. 0.02,0.01,0.005,0.0025) and write "
                        "dt_study.json/png instead of the single-step outputs")
    g.add_argument("--methods", default=None, metavar="as,clf",
                   help="methods to run (default: as,clf)")
    g.add_argument("--workers", type=int, default=None,
                   help="processes the runs are split over (default: min(2, CPUs))")
    g.add_argument("--no-batch-all", dest="no_batch_all", action="store_const", const=True, default=None,
                   help="simulate graph by graph and method by method instead of one batch of all")
    cluster.add_arguments(g)
    g.add_argument("--no-progress", dest="no_progress", action="store_const", const=True, default=None,
                   help="hide the progress bar")
    g.add_argument("--no-figures", dest="no_figures", action="store_const", const=True, default=None,
                   help="skip the figures")
    return parser


def parse_experiment_args(argv):
    """argv -> (params, graphs, options dict) with every experiment flag checked (one-line errors)."""
    parser = build_parser()
    params, graphs, ex = cli_common.parse(argv, parser)
    runs = 50 if ex.get("runs") is None else ex["runs"]
    if runs < 1:
        raise CliError(f"--runs must be at least 1, got {runs}")
    if params.seed < 0:
        raise CliError(f"--seed must be non-negative, got {params.seed}")
    record_dt = 0.1 if ex.get("record_dt") is None else float(ex["record_dt"])
    if not (record_dt > 0) or not np.isfinite(record_dt):
        raise CliError(f"--record-dt must be a positive number, got {record_dt}")
    out = ex.get("out") or os.path.join("results", "experiment")
    if os.path.exists(out) and not os.path.isdir(out):
        raise CliError(f"--out {out!r} exists and is not a folder")
    methods = comma_list(ex.get("methods") or ",".join(METHODS), "--methods", METHODS, noun="method")
    dts = None
    if ex.get("dt_study") is not None:
        dts = []
        for item in comma_list(str(ex["dt_study"]), "--dt-study", noun="step"):
            try:
                h = float(item)
            except ValueError:
                raise CliError(f"--dt-study: {item!r} is not a number") from None
            cli_common.check_whole_steps(params.replace(dt=h))  # positive, stable, T/h whole
            dts.append(h)
    workers = min(2, os.cpu_count() or 1) if ex.get("workers") is None else ex["workers"]
    if workers < 1:
        raise CliError(f"--workers must be at least 1, got {workers}")
    opts = dict(workers=workers, batch_all=not ex.get("no_batch_all"), runs=runs, out=out,
                backend=ex.get("backend") or "centralized",
                backend_options=_backend_options(ex.get("backend_option") or []),
                exact=bool(ex.get("exact")), record_dt=record_dt, dts=dts, methods=methods,
                progress=not ex.get("no_progress"), figures=not ex.get("no_figures"),
                formation=ex.get("formation"), initial=ex.get("initial"), edges=ex.get("edges"),
                config_file=ex.get("config_file"), **cluster.options(ex))
    cli_common.print_warnings(ex["warnings"])
    return params, graphs, opts


def _backend_options(items: Sequence[str]) -> dict:
    import yaml

    out = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise CliError(f"--backend-option {item!r} is not KEY=VALUE")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise CliError(f"--backend-option {item!r}: value is not a YAML scalar") from None
    return out


# ------------------------------------------------------------------------------------------ run
def make_config(params: Params, graphs, seeds, opts: dict, record_every: int) -> dict:
    """The "config" block of summary.json and dt_study.json: what it takes to repeat the run."""
    cfg = {"params": params.to_dict(),
           "graphs": {g.name: np.asarray(g.edges).tolist() for g in graphs},
           "methods": list(opts["methods"]), "runs": int(opts["runs"]), "seed": int(params.seed),
           "seeds": [int(s) for s in seeds], "backend": opts["backend"],
           "backend_options": opts["backend_options"], "exact": bool(opts["exact"]),
           "record_dt": opts["record_dt"], "record_every": int(record_every),
           "workers": int(opts.get("workers", 1)), "batch_all": bool(opts.get("batch_all", False)),
           "formation": None if opts.get("formation") is None else np.asarray(opts["formation"]).tolist(),
           "initial": None if opts.get("initial") is None else np.asarray(opts["initial"]).tolist(),
           "config_file": opts.get("config_file")}
    if opts.get("dts") is not None:
        cfg["dt_study"] = list(opts["dts"])
    return cfg


def experiment(params: Params, graphs, opts: dict, simulate: Callable | None = None) -> dict:
    """Run the experiment and write its outputs; returns the summary dict."""
    backend = backends.load(opts["backend"], opts["batch_all"], simulate, opts.get("runner"))
    kwargs = backends.simulate_options(backend, opts)
    seeds = [params.seed + r for r in range(opts["runs"])]
    record_every = backends.record_every_for(params, opts["record_dt"])
    prov = provenance()  # at the start: the code that runs is the code loaded now
    total = len(graphs) * len(opts["methods"]) * params.steps
    bar = progress_bar(opts["progress"], total)
    t0 = time.perf_counter()
    try:
        results = backends.run_all(backend, params, graphs, seeds, opts["methods"], record_every, kwargs, bar,
                                   opts["workers"])
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    prov["wall_time_s"] = round(wall, 3)
    summary = {"schema": SCHEMA, "provenance": prov,
               "config": make_config(params, graphs, seeds, opts, record_every),
               "results": summarize_all(results)}
    with Staging(opts["out"], "summary.json") as stage:
        save_timeseries(stage.path("timeseries.npz"), results, seeds)
        if opts["figures"]:
            from bearing_as_sim.cli import figures
            for graph in graphs:
                figures.experiment_figure(graph.name, results[graph.name], stage.path(f"{graph.name}.png"))
        write_json(stage.path("summary.json"), summary)
    print(format_table(summary["results"], f"results ({opts['runs']} runs, T = {params.duration:g} s, "
                                            f"dt = {params.dt:g} s, backend {opts['backend']}, "
                                            f"{wall:.1f} s wall)"))
    paired = format_paired(results)
    if paired:
        print(paired)
    print(f"wrote {os.path.join(opts['out'], 'summary.json')}, timeseries.npz"
          + (", " + ", ".join(f"{g.name}.png" for g in graphs) if opts["figures"] else ""))
    return summary


def dt_study(params: Params, graphs, opts: dict, simulate: Callable | None = None) -> dict:
    """Repeat the experiment at each step in opts['dts']; write dt_study.json and dt_study.png."""
    backend = backends.load(opts["backend"], opts["batch_all"], simulate, opts.get("runner"))
    kwargs = backends.simulate_options(backend, opts)
    seeds = [params.seed + r for r in range(opts["runs"])]
    prov = provenance()  # at the start: the code that runs is the code loaded now
    total = sum(len(graphs) * len(opts["methods"]) * params.replace(dt=h).steps for h in opts["dts"])
    bar = progress_bar(opts["progress"], total)
    by_dt, walls = [], []
    try:
        for h in opts["dts"]:
            p = params.replace(dt=h)
            t0 = time.perf_counter()
            res = backends.run_all(backend, p, graphs, seeds, opts["methods"],
                                   backends.record_every_for(p, opts["record_dt"]), kwargs, bar, opts["workers"])
            walls.append(round(time.perf_counter() - t0, 3))
            by_dt.append(summarize_all(res))
    finally:
        if bar is not None:
            bar.close()
    prov["wall_time_s"] = round(sum(walls), 3)
    study = {"schema": SCHEMA, "provenance": prov,
             "config": make_config(params, graphs, seeds, opts, backends.record_every_for(params, opts["record_dt"])),
             "dt": list(opts["dts"]), "wall_time_s": walls,
             "results": {g.name: {m: [summ[g.name][m] for summ in by_dt] for m in opts["methods"]}
                         for g in graphs}}
    with Staging(opts["out"], "dt_study.json") as stage:
        if opts["figures"]:
            from bearing_as_sim.cli import figures
            figures.dt_study_figure(study, stage.path("dt_study.png"))
        write_json(stage.path("dt_study.json"), study)
    print(f"step study ({opts['runs']} runs, T = {params.duration:g} s, backend {opts['backend']})")
    print(format_dt_table(opts["dts"], by_dt))
    print(f"wrote {os.path.join(opts['out'], 'dt_study.json')}" + (", dt_study.png" if opts["figures"] else ""))
    return study


def main(argv: Sequence[str] | None = None, simulate: Callable | None = None) -> int:
    params, graphs, opts = parse_experiment_args(argv)
    with cluster.connect(opts["cluster"], opts["cluster_timeout"]) as opts["runner"]:
        if opts["dts"] is not None:
            dt_study(params, graphs, opts, simulate)
        else:
            experiment(params, graphs, opts, simulate)
    return 0
