"""The run contract every engine keeps: which jobs it accepts, when it records, and the recorded series.

Backends of `experiment` (centralized, distributed) and the simulator node all follow it, so that their
results can be compared file for file (docs/DESIGN.md, "Simulator result contract")."""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import METHODS, ParamError, Params

# Per-step series of one run, in this order (summary/series.npz layout of the bringup and inproc runs).
SERIES_KEYS = ("t", "lambda4", "lambda5", "estimation_error", "formation_error", "max_speed", "lambda4_hat",
               "formation_error_yawfree",
               # the smallest pairwise distance at the step (World.metrics)
               "min_pair_distance",
               # the sensing framework at the step (World.metrics): edges seen, 1.0 if it is IBR (else 0.0)
               "sensing_edges", "sensing_rigid")


def check_job(graph: Graph, params: Params, method: str, seeds) -> None:
    """One-line ParamError for a job no backend can run."""
    if method not in METHODS:
        raise ParamError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if graph.n != params.n:
        raise ParamError(f"graph '{graph.name}' has {graph.n} drones but params.n = {params.n}")
    if len(seeds) == 0:
        raise ParamError("no runs: seeds is empty")


def default_record_every(params: Params) -> int:
    """Record once per simulated second (at least every step)."""
    return max(1, int(round(1.0 / params.dt)))


def resolve_record_every(params: Params, record_every: int | None) -> int:
    """`record_every` steps, or the default when None; a ParamError when it is not positive."""
    every = default_record_every(params) if record_every is None else int(record_every)
    if every < 1:
        raise ParamError(f"record_every must be a positive number of steps, got {every}")
    return every


def is_record_step(step: int, steps: int, record_every: int) -> bool:
    """Recorded: every `record_every`-th step from 0, and always the last one (t = T)."""
    return step % record_every == 0 or step == steps


def record_steps(steps: int, record_every: int) -> list[int]:
    """The recorded steps of a run of `steps` steps, ascending (0 and `steps` included)."""
    return [k for k in range(steps + 1) if is_record_step(k, steps, record_every)]


def sensing_means(sensing_edges, sensing_rigid) -> dict:
    """{"sensing_edges_mean", "rigid_fraction"}: the means over the recorded steps of a run's sensing_edges
    and sensing_rigid (0/1) series (None when nothing was recorded); with the default sensor these are the
    number of edges and the fraction of steps at which the whole graph is IBR."""
    e, r = np.asarray(sensing_edges, dtype=float), np.asarray(sensing_rigid, dtype=float)
    return {"sensing_edges_mean": float(np.mean(e)) if e.size else None,
            "rigid_fraction": float(np.mean(r)) if r.size else None}
