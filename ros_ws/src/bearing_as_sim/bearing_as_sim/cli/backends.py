"""The experiment's backends and how it calls them.

Each backend declares which of the experiment's options its `simulate` takes and whether it has
`simulate_many` (every (graph, method) job advanced in one batch). An option the chosen backend does not
declare is refused with a one-line error, never passed on to be silently ignored."""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bearing_as_agent.core.params import VEHICLES, Params
from bearing_as_agent.core.vehicle import MODELS
from bearing_as_sim.cli.common import CliError
from bearing_as_sim.cli.stats import REQUIRED_STATS

# --backend NAME -> the module holding its simulate (and simulate_many); imported only when chosen, so that a
# missing backend is a one-line error
BACKENDS = {"centralized": "bearing_as_sim.engines.centralized", "distributed": "bearing_as_sim.engines.distributed"}


@dataclass(frozen=True)
class Declaration:
    """What a backend's `simulate(graph, params, seeds, method, record_every=..., **options)` takes.

    `options`: the experiment's own keywords it accepts, among exact (--exact), progress (callable(k) after k
    steps), workers (runs split over processes), p_des (--formation) and p0 (--initial); --backend-option
    values are passed as given. `batched`: the module has `simulate_many(jobs, params, record_every=,
    workers=, progress=, **options)`, with the same options. `vehicles`: the Params.vehicle values it flies."""
    options: frozenset[str]
    batched: bool
    vehicles: frozenset[str] = frozenset(VEHICLES)


DECLARED = {
    "centralized": Declaration(frozenset({"exact", "progress", "workers"}), batched=True,
                               vehicles=frozenset(MODELS)),     # the core models, as engines/centralized.check_vehicle
    "distributed": Declaration(frozenset({"progress", "workers"}), batched=False),
}


@dataclass(frozen=True)
class Backend:
    """A chosen backend: its functions and the options it takes (simulate_many None: job by job)."""
    name: str
    simulate: Callable
    simulate_many: Callable | None
    options: frozenset[str]
    vehicles: frozenset[str] = frozenset(VEHICLES)


def load(name: str, batch: bool = True, simulate: Callable | None = None, runner=None) -> Backend:
    """The backend `name`; with batch=False, or a `simulate` passed in (tests: it stands in for the backend's
    simulate, with the same declared options), the experiment calls simulate job by job. `runner` (a
    cli.cluster.Cluster, or None): the backend's calls run on that cluster."""
    backend = _load(name, batch, simulate)
    return backend if runner is None else runner.bind(backend)


def _load(name: str, batch: bool, simulate: Callable | None) -> Backend:
    declared = DECLARED[name]
    if simulate is not None:
        return Backend(name, simulate, None, declared.options, declared.vehicles)
    module_name = BACKENDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is None or not module_name.startswith(exc.name):
            raise  # the backend exists but one of its own imports is missing: a real error
        raise CliError(f"--backend {name}: module {module_name} is not available in this checkout") from None
    if getattr(module, "simulate", None) is None:
        raise CliError(f"--backend {name}: {module_name} has no simulate()")
    many = None
    if declared.batched and batch:
        many = getattr(module, "simulate_many", None)
        if many is None:
            raise CliError(f"--backend {name}: {module_name} has no simulate_many()")
    return Backend(name, module.simulate, many, declared.options, declared.vehicles)


def simulate_options(backend: Backend, opts: dict) -> dict:
    """The keywords every simulate call gets from the experiment's options (one-line error for an option the
    backend does not take)."""
    kwargs = dict(opts["backend_options"])
    if opts["exact"]:
        if "exact" not in backend.options:
            raise CliError(f"--exact is not supported by the {backend.name} backend")
        kwargs["exact"] = True
    for key, name in (("formation", "p_des"), ("initial", "p0")):
        if opts.get(key) is not None:
            if name not in backend.options:
                raise CliError(f"--{key} is not supported by the {backend.name} backend")
            kwargs[name] = np.asarray(opts[key])
    return kwargs


def check_vehicle(backend: "Backend | str", params: Params) -> None:
    """One-line error, before any work, for a vehicle the backend (a Backend, or a name: the bringup's
    transports fly the World of the distributed backend) cannot fly, or whose library is missing."""
    name, vehicles = ((backend, DECLARED[backend].vehicles) if isinstance(backend, str)
                      else (backend.name, backend.vehicles))
    if params.vehicle not in vehicles:
        raise CliError(f"--vehicle {params.vehicle} is not supported by the {name} backend (it flies "
                       f"{', '.join(sorted(vehicles))}); use --backend distributed")
    if params.vehicle == "rotorpy":
        from bearing_as_agent.core.rotorpy_vehicle import check_available
        check_available()


def record_every_for(params: Params, record_dt: float) -> int:
    """Steps between recorded samples: the recording interval is fixed in seconds so that a dt study
    records the same instants at every step."""
    return max(1, int(round(record_dt / params.dt)))


def run_all(backend: Backend, params: Params, graphs, seeds, methods, record_every: int, options: dict,
            bar=None, workers: int = 1) -> dict:
    """{graph name: {method: result dict}} for every graph and method, from the same seeds.

    With simulate_many every (graph, method) job is advanced in one batch split over `workers` processes;
    otherwise job by job (the runs of one job split over `workers` when the backend takes it)."""
    check_vehicle(backend, params)
    results: dict = {}
    if backend.simulate_many is not None:
        jobs = [(g, m, list(seeds)) for g in graphs for m in methods]
        kwargs = dict(options)
        if bar is not None:
            bar.set_description("all graphs/methods")
            kwargs["progress"] = progress_adapter(bar, len(jobs))
        t0 = time.perf_counter()
        out = backend.simulate_many(jobs, params, record_every=record_every, workers=workers, **kwargs)
        wall = time.perf_counter() - t0
        for (g, m, _), res in zip(jobs, out):
            res = {k: np.asarray(v) for k, v in res.items()}
            res["_wall_s"] = np.asarray(wall)
            check_result(res, len(seeds), g.name, m)
            results.setdefault(g.name, {})[m] = res
        return results
    if workers > 1 and "workers" in backend.options:
        options = dict(options, workers=workers)
    for graph in graphs:
        results[graph.name] = {}
        for method in methods:
            kwargs = dict(options)
            if bar is not None and "progress" in backend.options:
                bar.set_description(f"{graph.name}/{method}")
                kwargs["progress"] = progress_adapter(bar, 1)
            t0 = time.perf_counter()
            res = backend.simulate(graph, params, list(seeds), method, record_every=record_every, **kwargs)
            res = {k: np.asarray(v) for k, v in res.items()}
            res["_wall_s"] = np.asarray(time.perf_counter() - t0)
            check_result(res, len(seeds), graph.name, method)
            results[graph.name][method] = res
    return results


def progress_adapter(bar, jobs: int):
    """simulate calls progress(k) with the number of steps just completed (an increment, possibly a
    fraction when split over workers); one batch of `jobs` jobs advances them all at once. On a cluster
    (cli.cluster) progress(k, note) also says how many chunks and runs are done."""
    def progress(k=1, note=None):
        bar.update(float(k) * jobs)
        if note:
            bar.set_postfix_str(note, refresh=False)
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
