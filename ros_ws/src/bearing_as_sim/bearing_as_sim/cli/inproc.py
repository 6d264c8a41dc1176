"""The bringup's `--transport inproc`: the same Agents and World in this process, without ROS
(engines.distributed simulate, run 0 of seed S), with its result in the bringup's layout (series.npz, and the
summary that the bringup writes with run.png) so that the two transports can be compared file for file."""
from __future__ import annotations

import os
import time

import numpy as np

from bearing_as_sim.cli import run_summary
from bearing_as_sim.engines.contract import SERIES_KEYS
from bearing_as_sim.ros.results import FINAL_KEYS, run_outcome

STALE = ("summary.json", "series.npz", "run.png", "sim_result.json")  # of an earlier run


def run_inproc(params, graph, dist, opts, simulate) -> dict:
    """Run `simulate` (engines.distributed.simulate, which the bringup imports: from a command the engine is
    two imports away, docs/DESIGN.md), write series.npz into opts["out"] and return the summary (the bringup
    writes it, and the figure)."""
    out = opts["out"]
    os.makedirs(out, exist_ok=True)
    for stale in STALE:
        if os.path.exists(os.path.join(out, stale)):
            os.remove(os.path.join(out, stale))
    t0 = time.monotonic()
    res = simulate(graph, params, [params.seed], opts["method"], record_every=opts["record_every"], dist=dist)
    wall = time.monotonic() - t0
    series = {k: np.asarray(res[k][0] if k != "t" else res[k], dtype=float) for k in SERIES_KEYS if k in res}
    np.savez(os.path.join(out, "series.npz"), **series)
    final = {k: float(res[f"{k}_final"][0]) for k in FINAL_KEYS if k != "lambda5"}
    final["lambda5"] = float(series["lambda5"][-1]) if "lambda5" in series else None
    final.update({k: float(res[k][0]) for k in ("peak_speed", "sensing_edges_mean", "rigid_fraction", "min_distance",
                                                 "flown_speed_peak", "accel_peak")},
                 below_ds_steps=int(res["below_ds_steps"][0]),
                 p_final=res["p_final"][0], p_hat_final=res["p_hat_final"][0])
    sim = {"status": "completed", "error": "",
           **run_outcome(step=params.steps, steps_total=params.steps, dt=params.dt, wall=wall, final=final),
           "rejected_messages": int(res["rejected_count"][0]), "missed_deadlines": 0,
           "odometry_missing": int(res["odometry_missing_count"][0]),
           "missed_deadline_rate": 0.0, "latency_ms": None}
    agents = [{"id": i, "pid": os.getpid(), "neighbors": list(graph.neighbors[i])} for i in range(graph.n)]
    summary = run_summary.summary(params, graph, dist, opts, sim, "completed", "", wall, agents, 0)
    for key in ("logs", "ros_params", "processes"):  # no processes in this transport
        summary["files"].pop(key, None)
    return summary
