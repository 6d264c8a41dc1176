"""summary.json of one bringup run (over ROS or in process): the simulator's result, one entry per agent
process, the run's status and exit code, and where its other files are."""
from __future__ import annotations

import json
import os
from dataclasses import fields

import numpy as np

from bearing_as_sim.cli.provenance import provenance

SCHEMA = 1
FILES = {"series": "series.npz", "figure": "run.png", "ros_params": "params.yaml", "processes": "processes.json",
         "logs": "logs/"}
# copied from the simulator's result (sim_result.json) as they are, null when absent
KEYS_FROM_RESULT = ("steps", "sim_time_s", "wall_time_s", "lambda4_final", "estimation_error_final",
                    "formation_error_final", "formation_error_yawfree_final", "peak_speed", "rejected_messages", "missed_deadlines", "latency_ms",
                    "odometry_missing",
                    "sensing_edges_mean", "rigid_fraction", "min_distance", "below_ds_steps",
                    "flown_speed_peak", "accel_peak")
NO_RESULT = "the simulator wrote no result (see logs/sim.log)"


def read_sim_result(out: str) -> dict:
    """The simulator's sim_result.json in `out`, {} when it wrote none."""
    path = os.path.join(out, "sim_result.json")
    if not os.path.exists(path):
        return {}
    with open(path, "r", encoding="utf-8") as fh:
        return json.load(fh)


def with_dead_processes(res: dict, dead: list[int]) -> dict:
    """The simulator's agent_dead fault made to name the drones whose process had exited when the simulator
    stopped. The simulator sees only who did not answer: a composed process runs several drones, some of
    which may have answered the step just before it died; and in lockstep a live neighbour of a dead drone
    cannot answer either (it waits for the dead one's state). Drones named but alive are said to have waited."""
    fault = res.get("fault")
    if res.get("status") != "agent_dead" or not fault or not dead:
        return res
    named = [int(i) for i in fault["drones"]]
    drones = sorted({int(i) for i in dead})
    if drones == sorted(named):
        return res
    old, new = ", ".join(map(str, named)), ", ".join(map(str, drones))
    error = res.get("error", "").replace(f"drone(s) {old} ", f"drone(s) {new} ", 1) + "; their process exited"
    waited = sorted(set(named) - set(drones))
    if waited:
        error += f" (drone(s) {', '.join(map(str, waited))}, alive, waited for them)"
    return {**res, "fault": {**fault, "drones": drones}, "error": error}


def outcome(res: dict, sim_code: int | None, sig: int | None, backstop_error: str = "") -> tuple[str, str, int]:
    """(status, error, exit code): 128 + signal after a signal (status "interrupted"), 0 when the simulator
    completed and exited cleanly, else 1. `backstop_error`: an agent died and the simulator did not say so."""
    status = res.get("status", "no_result")
    error = res.get("error", "") or ("" if res else NO_RESULT)
    if backstop_error and sig is None:
        status, error = "agent_dead", backstop_error
    if sig is not None:
        return "interrupted", error, 128 + int(sig)
    if sim_code == 0 and status == "completed":
        return status, error, 0
    return status, error, 1


def agent_entries(graph, procs: dict, killed, res: dict, cpu_start: dict, cpu_end: dict) -> list[dict]:
    """One entry per drone: its process, what the simulator counted against it, and its CPU fraction over
    the running phase (`cpu_start` / `cpu_end`: CPU seconds by name and the sampling time under "_t")."""
    agents = []
    run_wall = (cpu_end.get("_t", 0) - cpu_start.get("_t", 0)) if cpu_start else 0.0
    for i in range(graph.n):
        k = f"drone_{i}"
        p = procs[k]
        cpu = (cpu_end.get(k, np.nan) - cpu_start.get(k, np.nan)) if cpu_start else np.nan
        agents.append({"id": i, "pid": p.pid, "neighbors": list(graph.neighbors[i]),
                       "exit_code": p.returncode, "killed": k in killed,
                       "rejected_messages": _idx(res.get("rejected_by_drone"), i),
                       "missed_deadlines": _idx(res.get("missed_by_drone"), i),
                       "odometry_missing": _idx(res.get("odometry_missing_by_drone"), i),
                       "cpu_fraction": _num(cpu / run_wall) if run_wall > 0 else None,
                       "log": os.path.join("logs", f"{k}.log")})
    return agents


def summary(params, graph, dist, opts: dict, res: dict, status: str, error: str, wall: float, agents,
            code: int) -> dict:
    """The summary dict of a run of `graph` with `params`, `dist` and the bringup's `opts`."""
    prov = provenance(wall)
    prov.update(domain_id=opts["domain_id"],
                discovery_range=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
                rmw=os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    s = {"schema": SCHEMA, "provenance": prov, "n": graph.n, "graph": graph.name,
         "method": opts["method"], "mode": opts["mode"], "transport": opts["transport"],
         "preset": opts.get("preset", "paper")}
    for k in KEYS_FROM_RESULT:
        s[k] = res.get(k)
    s["agents"] = agents
    s.update(status=status, error=error, fault=res.get("fault"), exit_code=code, edges=graph.edge_list(),
             seed=params.seed, rate_hz=1.0 / params.dt, dt=params.dt,
             rounds=dist.rounds, steps_planned=params.steps,
             steps_per_s=res.get("steps_per_s"), lambda5_final=res.get("lambda5_final"),
             missed_deadline_rate=res.get("missed_deadline_rate"),
             tick_lateness_ms=res.get("tick_lateness_ms"), sim_overruns=res.get("sim_overruns"),
             missed_steps_histogram_s=res.get("missed_steps_histogram_s"), p_final=res.get("p_final"),
             p_hat_final=res.get("p_hat_final"), lambda4_hat_final=res.get("lambda4_hat_final"),
             params=params.to_dict(), dist_params={f.name: getattr(dist, f.name) for f in fields(dist)},
             files=dict(FILES))
    return s


def rejected_by_reason(counts) -> dict:
    """The rejections of every receiver (the agents' and the simulator's {reason: count}) added up by reason."""
    total: dict = {}
    for c in counts:
        for k, v in c.items():
            total[k] = total.get(k, 0) + int(v)
    return total


def write(out: str, summary: dict) -> str:
    """summary.json in `out`, written whole or not at all (its presence means "done"); returns its path."""
    path = os.path.join(out, "summary.json")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(jsonable(summary), fh, indent=1)
    os.replace(tmp, path)
    return path


def result_line(path: str, summary: dict) -> str:
    """The bringup's last line: where the summary is and the run's headline numbers."""
    # the yaw-free task leaves the formation free to turn about z: its error is the one after the best turn
    yaw_free = (summary.get("params") or {}).get("formation_task") == "yaw-free"
    formation = (f"formation error (yaw-free) {summary.get('formation_error_yawfree_final')}" if yaw_free else
                 f"formation error {summary.get('formation_error_final')}")
    return (f"results: {path} (status {summary['status']}, {summary.get('steps')} steps, lambda4 "
            f"{summary.get('lambda4_final')}, estimation error {summary.get('estimation_error_final')}, "
            f"{formation}, min distance {summary.get('min_distance')})")


def jsonable(v):
    """`v` with numpy scalars as Python numbers and non-finite floats as None (JSON has no NaN)."""
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _idx(lst, i):
    return None if not lst or i >= len(lst) else lst[i]


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)

