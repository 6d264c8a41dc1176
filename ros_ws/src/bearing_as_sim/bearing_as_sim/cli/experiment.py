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

import importlib
import inspect
import json
import os
import shutil
import sys
import time
from typing import Any, Callable, Sequence

import numpy as np

from bearing_as_agent.core.params import METHODS, Params
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError
from bearing_as_sim.cli.provenance import provenance

SCHEMA = 1
METHOD_LABEL = {"as": "AS", "clf": "CLF-only"}
# The four statistics that summary.json must carry for each (graph, method); "std" is the sample std.
REQUIRED_STATS = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed")
# Extra per-run scalars reported when the backend provides them (same {"mean", "std"} layout).
EXTRA_STATS = ("cbf_active_fraction", "cbf_infeasible_count", "tie_fraction")
BACKENDS = {"centralized": "bearing_as_sim.engines.centralized", "distributed": "bearing_as_sim.engines.distributed"}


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
    methods = _split_list(ex.get("methods") or "as,clf", "--methods")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise CliError(f"unknown method {bad[0]!r}; choose among as, clf")
    dts = None
    if ex.get("dt_study") is not None:
        dts = []
        for item in _split_list(str(ex["dt_study"]), "--dt-study"):
            try:
                h = float(item)
            except ValueError:
                raise CliError(f"--dt-study: {item!r} is not a number") from None
            cli_common.check_whole_steps(params.replace(dt=h).validate())  # positive, stable, T/h whole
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
                config_file=ex.get("config_file"))
    return params, graphs, opts


def _split_list(text: str, flag: str) -> list[str]:
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(not s for s in items):
        raise CliError(f"{flag} {text!r}: empty item in the comma-separated list")
    return items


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


# ----------------------------------------------------------------------------------------- backend
def load_backend(backend: str):
    """The backend module (lazily imported so that a missing backend gives a one-line error)."""
    module_name = BACKENDS[backend]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is None or not module_name.startswith(exc.name):
            raise  # the backend exists but one of its own imports is missing: a real error
        raise CliError(f"--backend {backend}: module {module_name} is not available in this checkout") from None
    if getattr(module, "simulate", None) is None:
        raise CliError(f"--backend {backend}: {module_name} has no simulate()")
    return module


def load_simulate(backend: str) -> Callable:
    """The backend's `simulate(graph, params, seeds, method, record_every=..., **options)`."""
    return load_backend(backend).simulate


def _accepts(func: Callable, name: str, explicit: bool = False) -> bool:
    """Does `func` take keyword `name`? With explicit=True a **kwargs catch-all does not count (a backend
    that would silently ignore the option must reject it instead)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return not explicit
    if name in sig.parameters:
        return True
    return not explicit and any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())


def record_every_for(params: Params, record_dt: float) -> int:
    """Steps between recorded samples: the recording interval is fixed in seconds so that a dt study
    records the same instants at every step."""
    return max(1, int(round(record_dt / params.dt)))


# --------------------------------------------------------------------------------------- running
def run_all(simulate: Callable, params: Params, graphs, seeds, methods, record_every: int,
            options: dict, bar=None, simulate_many: Callable | None = None, workers: int = 1) -> dict:
    """{graph name: {method: result dict}} for every graph and method, from the same seeds.

    With a backend `simulate_many(jobs, params, record_every, ..., workers=)` (the centralized one), every
    (graph, method) job is advanced in one batch split over `workers` processes; otherwise job by job."""
    results: dict = {}
    if simulate_many is not None:
        jobs = [(g, m, list(seeds)) for g in graphs for m in methods]
        kwargs = dict(options)
        if bar is not None:
            bar.set_description("all graphs/methods")
            kwargs["progress"] = _progress_adapter(bar, len(jobs))
        t0 = time.perf_counter()
        out = simulate_many(jobs, params, record_every=record_every, workers=workers, **kwargs)
        wall = time.perf_counter() - t0
        for (g, m, _), res in zip(jobs, out):
            res = {k: np.asarray(v) for k, v in res.items()}
            res["_wall_s"] = np.asarray(wall)
            check_result(res, len(seeds), g.name, m)
            results.setdefault(g.name, {})[m] = res
        return results
    if workers > 1 and _accepts(simulate, "workers", explicit=True):
        options = dict(options, workers=workers)
    for graph in graphs:
        results[graph.name] = {}
        for method in methods:
            kwargs = dict(options)
            if bar is not None and _accepts(simulate, "progress"):
                bar.set_description(f"{graph.name}/{method}")
                kwargs["progress"] = _progress_adapter(bar, 1)
            t0 = time.perf_counter()
            res = simulate(graph, params, list(seeds), method, record_every=record_every, **kwargs)
            res = {k: np.asarray(v) for k, v in res.items()}
            res["_wall_s"] = np.asarray(time.perf_counter() - t0)
            check_result(res, len(seeds), graph.name, method)
            results[graph.name][method] = res
    return results


def _progress_adapter(bar, jobs: int):
    """simulate calls progress(k) with the number of steps just completed (an increment, possibly a
    fraction when split over workers); one batch of `jobs` jobs advances them all at once."""
    def progress(k=1, *_):
        bar.update(float(k) * jobs)
    return progress


def check_result(res: dict, runs: int, graph: str, method: str) -> None:
    """The backend must return the contract's arrays with the right shapes (else a bug, not bad input)."""
    for key in REQUIRED_STATS:
        if key not in res:
            raise RuntimeError(f"{graph}/{method}: backend result lacks {key!r}")
        if res[key].shape != (runs,):
            raise RuntimeError(f"{graph}/{method}: {key} has shape {res[key].shape}, expected ({runs},)")
    for key in ("t", "lambda4", "estimation_error", "formation_error"):
        if key not in res:
            raise RuntimeError(f"{graph}/{method}: backend result lacks {key!r}")


def stat(x) -> dict:
    """{"mean", "std"} across runs; std is the sample standard deviation (ddof = 1), null for one run."""
    x = np.asarray(x, dtype=float).ravel()
    mean = float(np.mean(x))
    std = float(np.std(x, ddof=1)) if x.size > 1 else None
    return {"mean": _finite_or_none(mean), "std": _finite_or_none(std)}


def _finite_or_none(v):
    return None if v is None or not np.isfinite(v) else v


def summarize(res: dict) -> dict:
    """One (graph, method) entry M of summary.json."""
    m = {"runs": int(np.asarray(res["lambda4_final"]).shape[0])}
    for key in REQUIRED_STATS:
        m[key] = stat(res[key])
    for key in EXTRA_STATS:
        if key in res:
            m[key] = stat(res[key])
    return m


def make_config(params: Params, graphs, seeds, opts: dict, record_every: int) -> dict:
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


def backend_kwargs(simulate: Callable, opts: dict) -> dict:
    kwargs = dict(opts["backend_options"])
    if opts["exact"]:
        if not _accepts(simulate, "exact"):
            raise CliError(f"--exact is not supported by the {opts['backend']} backend")
        kwargs["exact"] = True
    for key, name in (("formation", "p_des"), ("initial", "p0")):
        if opts.get(key) is not None:
            if not _accepts(simulate, name, explicit=True):
                raise CliError(f"--{key} is not supported by the {opts['backend']} backend")
            kwargs[name] = np.asarray(opts[key])
    return kwargs


# ---------------------------------------------------------------------------------------- output
def format_table(summaries: dict, title: str = "") -> str:
    """Plain-text results table: one row per (graph, method), mean ± std across runs."""
    cols = [("lambda4_final", "lambda4(T)", "{:.4g}"), ("estimation_error_final", "est. err(T) [m]", "{:.3g}"),
            ("formation_error_final", "form. err(T) [m]", "{:.3g}"), ("peak_speed", "peak |u| [m/s]", "{:.3g}"),
            ("cbf_active_fraction", "CBF active", "{:.3f}"), ("tie_fraction", "tied", "{:.3f}")]
    header = ["graph", "method", "runs"] + [c[1] for c in cols]
    rows = []
    for graph, by_method in summaries.items():
        for method, m in by_method.items():
            row = [graph, METHOD_LABEL.get(method, method), str(m["runs"])]
            for key, _, fmt in cols:
                s = m.get(key)
                if s is None or s["mean"] is None:
                    row.append("-")
                else:
                    sd = "-" if s["std"] is None else fmt.format(s["std"])
                    row.append(f"{fmt.format(s['mean'])} ± {sd}")
            rows.append(row)
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    out = [title] if title else []
    out += [line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    return "\n".join(out)


def format_paired(results: dict) -> str:
    """AS against CLF-only run by run (same seeds): ratio of mean final lambda4, mean paired difference of
    the final errors (AS - CLF-only, ± its standard error) and in how many runs AS has the lower error."""
    header = ["graph", "lambda4(T) AS/CLF", "est. err AS-CLF [m]", "AS lower est.", "form. err AS-CLF [m]",
              "AS lower form."]
    rows = []
    for graph, by in results.items():
        if not {"as", "clf"} <= set(by):
            continue
        a, c = by["as"], by["clf"]
        row = [graph]
        lam_c = float(np.mean(c["lambda4_final"]))
        row.append(f"{float(np.mean(a['lambda4_final'])) / lam_c:.3g}" if lam_c > 0 else "-")
        for key in ("estimation_error_final", "formation_error_final"):
            d = np.asarray(a[key], float) - np.asarray(c[key], float)
            se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else float("nan")
            row.append(f"{d.mean():+.3f} ± {se:.3f}")
            row.append(f"{int(np.sum(d < 0))}/{d.size}")
        rows.append(row)
    if not rows:
        return ""
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    return "\n".join(["AS vs CLF-only, paired by seed (difference ± standard error)", line(header),
                      "  ".join("-" * w for w in widths)] + [line(r) for r in rows])


def format_dt_table(dts, by_dt: list[dict]) -> str:
    """dt-study table: for each graph and method, the final metrics (mean ± std) at each step."""
    cols = [("lambda4_final", "lambda4(T)", "{:.4g}"), ("estimation_error_final", "est. err(T)", "{:.3g}"),
            ("formation_error_final", "form. err(T)", "{:.3g}"), ("peak_speed", "peak |u|", "{:.3g}")]
    header = ["graph", "method", "dt"] + [c[1] for c in cols]
    rows = []
    graphs = list(by_dt[0].keys())
    for graph in graphs:
        for method in by_dt[0][graph]:
            for h, summ in zip(dts, by_dt):
                m = summ[graph][method]
                row = [graph, METHOD_LABEL.get(method, method), f"{h:g}"]
                for key, _, fmt in cols:
                    s = m[key]
                    sd = "-" if s["std"] is None else fmt.format(s["std"])
                    row.append("-" if s["mean"] is None else f"{fmt.format(s['mean'])} ± {sd}")
                rows.append(row)
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows])


class Staging:
    """Write files into a hidden folder inside `out`, then rename them into place (the marker file last).

    On failure the staging folder is removed and `out` is left as it was."""

    def __init__(self, out: str, marker: str):
        self.out, self.marker = out, marker
        os.makedirs(out, exist_ok=True)
        self.dir = os.path.join(out, f".partial-{os.getpid()}-{time.time_ns()}")
        os.makedirs(self.dir)

    def path(self, name: str) -> str:
        return os.path.join(self.dir, name)

    def commit(self) -> None:
        names = sorted(os.listdir(self.dir), key=lambda n: n == self.marker)  # marker last
        old_marker = os.path.join(self.out, self.marker)
        if os.path.exists(old_marker):  # never leave an old marker next to half-replaced files
            os.remove(old_marker)
        for name in names:
            os.replace(os.path.join(self.dir, name), os.path.join(self.out, name))
        os.rmdir(self.dir)

    def abort(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def write_json(path: str, obj: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=2, allow_nan=False)
        fh.write("\n")


def save_timeseries(path: str, results: dict, seeds) -> None:
    arrays = {"seeds": np.asarray(seeds, dtype=np.int64)}
    for graph, by_method in results.items():
        for method, res in by_method.items():
            for key, value in res.items():
                if not key.startswith("_"):
                    arrays[f"{graph}/{method}/{key}"] = np.asarray(value)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


# ------------------------------------------------------------------------------------------ main
def _progress_bar(enabled: bool, total: int):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency; degrade quietly without it
        return None
    return tqdm(total=total, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr)


def _backend_functions(opts: dict, simulate: Callable | None):
    """(simulate, simulate_many or None). A simulate passed in (tests) is used job by job."""
    if simulate is not None:
        return simulate, None
    module = load_backend(opts["backend"])
    many = getattr(module, "simulate_many", None) if opts["workers"] >= 1 and opts["batch_all"] else None
    return module.simulate, many


def experiment(params: Params, graphs, opts: dict, simulate: Callable | None = None) -> dict:
    """Run the experiment and write its outputs; returns the summary dict."""
    simulate, many = _backend_functions(opts, simulate)
    kwargs = backend_kwargs(simulate, opts)
    seeds = [params.seed + r for r in range(opts["runs"])]
    record_every = record_every_for(params, opts["record_dt"])
    prov = provenance()  # at the start: the code that runs is the code loaded now
    total = len(graphs) * len(opts["methods"]) * params.steps
    bar = _progress_bar(opts["progress"], total)
    t0 = time.perf_counter()
    try:
        results = run_all(simulate, params, graphs, seeds, opts["methods"], record_every, kwargs, bar,
                          many, opts["workers"])
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    prov["wall_time_s"] = round(wall, 3)
    summary = {"schema": SCHEMA, "provenance": prov,
               "config": make_config(params, graphs, seeds, opts, record_every),
               "results": {g: {m: summarize(r) for m, r in by.items()} for g, by in results.items()}}
    stage = Staging(opts["out"], "summary.json")
    try:
        save_timeseries(stage.path("timeseries.npz"), results, seeds)
        if opts["figures"]:
            from bearing_as_sim.cli import figures
            for graph in graphs:
                figures.experiment_figure(graph.name, results[graph.name], stage.path(f"{graph.name}.png"))
        write_json(stage.path("summary.json"), summary)
        stage.commit()
    except BaseException:
        stage.abort()
        raise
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
    simulate, many = _backend_functions(opts, simulate)
    kwargs = backend_kwargs(simulate, opts)
    seeds = [params.seed + r for r in range(opts["runs"])]
    prov = provenance()  # at the start: the code that runs is the code loaded now
    total = sum(len(graphs) * len(opts["methods"]) * params.replace(dt=h).steps for h in opts["dts"])
    bar = _progress_bar(opts["progress"], total)
    by_dt, walls = [], []
    try:
        for h in opts["dts"]:
            p = params.replace(dt=h).validate()
            t0 = time.perf_counter()
            res = run_all(simulate, p, graphs, seeds, opts["methods"], record_every_for(p, opts["record_dt"]),
                          kwargs, bar, many, opts["workers"])
            walls.append(round(time.perf_counter() - t0, 3))
            by_dt.append({g: {m: summarize(r) for m, r in by.items()} for g, by in res.items()})
    finally:
        if bar is not None:
            bar.close()
    prov["wall_time_s"] = round(sum(walls), 3)
    study = {"schema": SCHEMA, "provenance": prov,
             "config": make_config(params, graphs, seeds, opts, record_every_for(params, opts["record_dt"])),
             "dt": list(opts["dts"]), "wall_time_s": walls,
             "results": {g.name: {m: [summ[g.name][m] for summ in by_dt] for m in opts["methods"]}
                         for g in graphs}}
    stage = Staging(opts["out"], "dt_study.json")
    try:
        if opts["figures"]:
            from bearing_as_sim.cli import figures
            figures.dt_study_figure(study, stage.path("dt_study.png"))
        write_json(stage.path("dt_study.json"), study)
        stage.commit()
    except BaseException:
        stage.abort()
        raise
    print(f"step study ({opts['runs']} runs, T = {params.duration:g} s, backend {opts['backend']})")
    print(format_dt_table(opts["dts"], by_dt))
    print(f"wrote {os.path.join(opts['out'], 'dt_study.json')}" + (", dt_study.png" if opts["figures"] else ""))
    return study


def main(argv: Sequence[str] | None = None, simulate: Callable | None = None) -> int:
    params, graphs, opts = parse_experiment_args(argv)
    if opts["dts"] is not None:
        dt_study(params, graphs, opts, simulate)
    else:
        experiment(params, graphs, opts, simulate)
    return 0
