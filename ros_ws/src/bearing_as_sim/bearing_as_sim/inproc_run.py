"""`bringup --transport inproc`: the same Agents and World in this process, without ROS
(distributed_backend.simulate, run 0 of seed S), written in the bringup's layout (summary.json, series.npz,
run.png) so that the two transports can be compared file for file."""
from __future__ import annotations

import os
import time

import numpy as np

from .sim_record import KEYS


def run(params, graph, dist, opts, bringup_cls) -> int:
    from .distributed_backend import simulate

    out = opts["out"]
    os.makedirs(out, exist_ok=True)
    for stale in ("summary.json", "series.npz", "run.png", "sim_result.json"):
        if os.path.exists(os.path.join(out, stale)):
            os.remove(os.path.join(out, stale))
    t0 = time.monotonic()
    res = simulate(graph, params, [params.seed], opts["method"], record_every=opts["record_every"], dist=dist)
    wall = time.monotonic() - t0
    series = {k: np.asarray(res[k][0] if k != "t" else res[k], dtype=float) for k in KEYS if k in res}
    np.savez(os.path.join(out, "series.npz"), **series)
    steps = params.steps
    sim = {"status": "completed", "error": "", "steps": steps, "sim_time_s": steps * params.dt,
           "wall_time_s": wall, "steps_per_s": steps / wall if wall > 0 else None,
           "lambda4_final": float(res["lambda4_final"][0]),
           "estimation_error_final": float(res["estimation_error_final"][0]),
           "formation_error_final": float(res["formation_error_final"][0]),
           "lambda5_final": float(series["lambda5"][-1]) if "lambda5" in series else None,
           "peak_speed": float(res["peak_speed"][0]),
           "rejected_messages": int(res["rejected_count"][0]), "missed_deadlines": 0,
           "missed_deadline_rate": 0.0, "latency_ms": None,
           "p_final": res["p_final"][0].tolist(), "p_hat_final": res["p_hat_final"][0].tolist()}
    b = bringup_cls(params, graph, dist, opts)
    agents = [{"id": i, "pid": os.getpid(), "neighbors": list(graph.neighbors[i])} for i in range(graph.n)]
    summary = b.summary_dict(sim, "completed", "", wall, agents, 0)
    summary["files"].pop("logs", None)
    summary["files"].pop("ros_params", None)
    summary["files"].pop("processes", None)
    b.finish(summary)
    return 0
