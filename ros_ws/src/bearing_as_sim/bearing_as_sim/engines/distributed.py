"""In-process distributed backend: N Agents and a World in lockstep, messages over a simulated network
(engines/network.py) that delivers each message only to the sender's graph neighbours, optionally late or
never.

Timing. A control step has R rounds (DistParams.rounds); global round k = t R + r. The message an agent
emits in round k is delivered (into the receiver's inbox) for round k + 1 + delay R, i.e. `delay` whole
control steps late, or dropped with probability `drop`; the initial messages are the handshake of the run,
always delivered at once (distributed/protocol.py: the same tags as the ROS agents). A receiver that gets
nothing new from a neighbour holds the last value.

`simulate` returns the DESIGN.md "Simulator result contract" plus the distributed estimates (below), so that
`experiment --backend distributed` and the centralized backend can be compared run for run.
Extra keys (R = runs, T_rec = recorded times):
- lambda4_hat (R, T_rec)       mean over drones of the Rayleigh-quotient estimate lambda4_hat_i;
- lambda4_hat_spread (R, T_rec) max_i - min_i of lambda4_hat_i;
- v4_alignment (R, T_rec)      |<v_hat, v4>|, v_hat the stacked per-drone v4 estimates (centred, unit);
- v4_cluster_alignment (R, T_rec) norm of v_hat's projection on the eigenvectors whose eigenvalue is within
                                  10% of lambda4 (the estimate converges into a near-tied cluster, not to v4);
- consensus_error (R, T_rec)   max over the two QP sums and the drones of |N z_i - S| / sum_i |input_i|
                               (S the exact sum of the raw inputs; the scale floored at 1% of its running max);
- with formation_task yaw-free (docs/method.md, "Formation tasks"):
  yaw_consensus_error (R, T_rec) max over drones of |N (z_A,i, z_B,i) - (A, B)| / S: the consensus estimates
                                 after the step's rounds against the exact sums core.formation.yaw_sums of the
                                 drones' estimates (S >= |(A, B)|, so 1e-3 turns theta by at most ~1e-3 / (|(A, B)| / S) rad);
  yaw_angle_error (R, T_rec)     max over drones of |theta_i - theta*|, the orientation each drone used at the
                                 step against theta* = atan2(B, A) of the exact sums (consensus error and the
                                 fit's one-step lag together) [rad];
  yaw_fit_held_count (R,)        sum over drones of the steps their fit was ill-conditioned (held theta);
- with the sensing model (Params.sensing_limited, or sensing=True; docs/ros.md, "Sensing constraints in the distributed system"):
  sensing_edges (R, T_rec)      edges seen in either direction (max(w_ij, w_ji) > 0) at the recorded steps;
  sensing_rigid (R, T_rec)      1.0 where that framework is infinitesimally bearing rigid (rank test), else 0;
  psi_final (R, N)              the headings at T;
- sensing_edges_mean, rigid_fraction (R,): the means of those two over the recorded steps, also with the default
  sensor (then the number of edges and the fraction of steps at which the whole graph is IBR, World.metrics);
  pair_fallbacks (R,)           edge blocks whose neighbour half was not available (the handshake step);
- rejected_count, stale_uses, dropped_count, silent_reports (R,): messages rejected by the receivers' audit,
  uses of a held (not previous-round) neighbour value, messages the network dropped, and steps at which some
  drone reported a silent neighbour;
- odometry_missing_count (R,): steps at which an agent had no odometry (0 here: the World always delivers it).
Vehicle (Params.vehicle): the World flies it (integrator, lag or rotorpy) and delivers each drone's odometry
and the relative velocities in proximity in its Measurements; min_distance, below_ds_steps (R,) come from the
World (every state t = 0..T), min_pair_distance (R, T_rec) from World.metrics, accel_peak, accel_mean, flown_speed_peak (R,)
from its flown velocities (World.accel_peak, accel_mean(), speed_peak), v_final (R, N, 3): as the centralized engine's.
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np

from bearing_as_agent.core import formation as FT
from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.config import DistParams

from bearing_as_sim.engines.contract import check_job, record_steps, resolve_record_every, sensing_means
from bearing_as_sim.engines.network import Network
from bearing_as_sim.engines.world import LISTS_MAX_N, World, motion_lists, motion_numpy

__all__ = ["Network", "simulate"]


def simulate(graph: Graph, params: Params, seeds, method: str, record_every: int | None = None,
             rounds: int | None = None, delay: int = 0, drop: float = 0.0, dist: DistParams | None = None,
             progress=None, workers: int = 1, sensing: bool | None = None, **dist_fields) -> dict:
    """Run len(seeds) distributed runs of `method` on `graph` (run r from seed seeds[r]); see module doc.
    `sensing`: None = the sensing model iff params.sensing_limited; True forces it (World and Agents), which at
    fov 360, sensing_range 0 reproduces the default path.
    `dist` (DistParams) and/or keyword overrides of its fields (e.g. qp_filter=10) set the estimator gains;
    `rounds` overrides dist.rounds. `workers` > 1 splits the runs over processes (results identical)."""
    check_job(graph, params, method, seeds)
    dist = DistParams() if dist is None else dist
    known = {f.name for f in fields(DistParams)}
    unknown = sorted(set(dist_fields) - known)
    if unknown:
        raise ParamError(f"unknown distributed-backend option(s): {', '.join(unknown)}")
    if dist_fields:
        dist = dist.replace(**dist_fields)
    if rounds is not None:
        dist = dist.replace(rounds=int(rounds))
    record_every = resolve_record_every(params, record_every)
    Network(graph, dist.rounds, delay, drop)            # validates delay and drop before any work
    seeds = [int(s) for s in seeds]
    workers = max(1, min(int(workers), len(seeds)))
    if workers == 1:
        runs = [_run(graph, params, s, method, record_every, dist, delay, drop, progress, sensing) for s in seeds]
    else:
        import concurrent.futures as cf
        import multiprocessing as mp
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_run, graph, params, s, method, record_every, dist, delay, drop, None, sensing)
                    for s in seeds]
            runs = []
            for f in futs:
                runs.append(f.result())
                if progress is not None:
                    progress(params.steps)
    out = {}
    for key in runs[0]:
        if key == "t":
            out[key] = runs[0][key]
        else:
            out[key] = np.stack([np.asarray(r[key]) for r in runs])
    return out


def _run(graph, params, seed, method, record_every, dist, delay, drop, progress, sensing=None) -> dict:
    n, steps, R = graph.n, params.steps, dist.rounds
    world = World(graph, params, seed, sensing=sensing)
    agents = [make_agent(graph, i, params, world.p_hat0[i], method=method, dist=dist, seed=seed, p_des=world.p_des,
                         psi0=float(world.psi[i]), sensing=world.sensing)
              for i in range(n)]
    net = Network(graph, R, delay, drop, seed)
    net.handshake([a.initial_message() for a in agents])
    rec_steps = record_steps(steps, record_every)
    rec_set = set(rec_steps)
    keys = ("lambda4", "lambda5", "estimation_error", "formation_error", "formation_error_yawfree",
            "max_speed", "min_pair_distance", "lambda4_hat",
            "lambda4_hat_spread", "v4_alignment", "v4_cluster_alignment", "consensus_error")
    yaw_free = params.yaw_free
    if yaw_free:
        keys += ("yaw_consensus_error", "yaw_angle_error")
    if world.sensing:
        keys += ("sensing_edges", "sensing_rigid")
    omega = np.zeros(n)
    rec = {k: np.zeros(len(rec_steps)) for k in keys}
    framework = np.zeros((2, len(rec_steps)))     # sensing_edges, sensing_rigid of every run (summary means)
    peak = 0.0
    chatter, chatter_steps, u_last = 0.0, 0, None          # as the centralized engine's BatchSim.record
    over_steps, over_peak = 0, 0.0
    cbf_active = 0
    ties = 0
    silent_reports = 0
    ri = 0
    k = 0
    last_report = 0
    u = np.zeros((n, 3))
    scale_max = np.zeros(2)
    for step in range(steps + 1):
        if step in rec_set or step == steps:     # the estimates are used at recorded steps and at the end
            p_hat_t = np.array([a.p_hat for a in agents])
        meas = [world.measurements(i, arrays=False) for i in range(n)]
        for r in range(R):
            boxes = net.inboxes(k)
            outs = [agents[i].step(meas[i] if r == 0 else None, boxes[i]) for i in range(n)]
            net.send([m for _, m in outs])
            k += 1
        for i in range(n):
            u[i] = outs[i][0]
        if world.sensing:   # heading rates: 0 and unused with the paper's sensor
            for i in range(n):
                omega[i] = agents[i].omega
        cbf_active += any(a.cbf_active_last for a in agents)
        # max_i |u_i - u_last_i| and max_i |u_i|: the World's motion figures with dt = 1 (plain Python below
        # LISTS_MAX_N drones, the same numbers)
        u_now = u.tolist() if n < LISTS_MAX_N else u.copy()
        motion = motion_lists if n < LISTS_MAX_N else motion_numpy
        change, _, speed = motion(u_now, u_now if u_last is None else u_last, 1.0)
        u_last = u_now
        peak = max(peak, speed)
        if params.u_max > 0:
            over_steps += speed - params.u_max > 1e-9 * params.u_max
            over_peak = max(over_peak, speed - params.u_max)
        if 2 * step >= steps and step > 0:
            chatter += change
            chatter_steps += 1
        if any(a.silent_neighbors() for a in agents):
            silent_reports += 1
        if step in rec_set:
            m = world.metrics(p_hat_t)
            w, V = world.spectrum()
            rec["lambda4"][ri], rec["lambda5"][ri] = m["lambda4"], m["lambda5"]
            rec["estimation_error"][ri] = m["estimation_error"]
            rec["formation_error"][ri] = m["formation_error"]
            rec["formation_error_yawfree"][ri] = m["formation_error_yawfree"]
            rec["max_speed"][ri] = speed
            rec["min_pair_distance"][ri] = m["min_pair_distance"]
            framework[:, ri] = m["sensing_edges"], float(m["sensing_rigid"])
            if world.sensing:
                rec["sensing_edges"][ri] = m["sensing_edges"]
                rec["sensing_rigid"][ri] = float(m["sensing_rigid"])
            ties += int(m["tied"])
            lam = np.array([a.lambda4_hat for a in agents])
            rec["lambda4_hat"][ri] = float(np.mean(lam))
            rec["lambda4_hat_spread"][ri] = float(np.max(lam) - np.min(lam))
            vh = np.array([a.v4_hat for a in agents])
            vh = (vh - vh.mean(axis=0)).reshape(-1)
            nv = np.linalg.norm(vh)
            if nv > 0:
                vh /= nv
                rec["v4_alignment"][ri] = abs(float(V[:, 0] @ vh))
                cl = w <= w[0] + 0.1 * abs(w[0])
                rec["v4_cluster_alignment"][ri] = float(np.linalg.norm(V[:, cl].T @ vh))
            r_in = np.array([a._qp_raw for a in agents])         # current raw inputs (N, 2)
            z = np.array([a.z_qp for a in agents])
            # relative to the sum of |inputs|, floored at 1% of its running maximum so that the error stays
            # meaningful once the formation is reached and every input tends to 0
            scale_now = np.sum(np.abs(r_in), axis=0)
            scale_max = np.maximum(scale_max, scale_now)
            scale = np.maximum(np.maximum(scale_now, 0.01 * scale_max), 1e-300)
            rec["consensus_error"][ri] = float(np.max(np.abs(n * z - r_in.sum(axis=0)) / scale))
            if yaw_free:
                A, B_, S = FT.yaw_sums(np.array([a.p_hat_used for a in agents]), world.p_des, graph.edges)
                ab = np.array([a.yaw_sums_hat[:2] for a in agents])
                rec["yaw_consensus_error"][ri] = float(np.max(np.hypot(ab[:, 0] - A, ab[:, 1] - B_)) / max(S, 1e-300))
                dth = np.array([a.theta for a in agents]) - np.arctan2(B_, A)
                rec["yaw_angle_error"][ri] = float(np.max(np.abs(np.angle(np.exp(1j * dth)))))
            ri += 1
        if step == steps:
            break
        world.step(u, omega if world.sensing else None)
        if progress is not None and step + 1 - last_report >= 200:
            progress(step + 1 - last_report)
            last_report = step + 1
    if progress is not None and steps - last_report > 0:
        progress(steps - last_report)
    out = dict(rec)
    out["t"] = np.array(rec_steps, dtype=float) * params.dt
    out["lambda4_final"] = rec["lambda4"][-1]
    out["estimation_error_final"] = rec["estimation_error"][-1]
    out["formation_error_final"] = rec["formation_error"][-1]
    out["formation_error_yawfree_final"] = rec["formation_error_yawfree"][-1]
    out["chatter"] = chatter / max(chatter_steps, 1)
    if params.u_max > 0:
        out["over_u_max_fraction"] = over_steps / (steps + 1)
        out["over_u_max_peak"] = over_peak
    out["peak_speed"] = peak
    out["min_distance"] = world.min_distance
    out["below_ds_steps"] = world.below_ds_steps
    out["accel_peak"] = world.accel_peak
    out["accel_mean"] = world.accel_mean()
    out["flown_speed_peak"] = world.speed_peak
    out["cbf_active_fraction"] = cbf_active / (steps + 1)
    out["cbf_infeasible_count"] = sum(a.cbf_infeasible_steps for a in agents)
    out["tie_fraction"] = ties / len(rec_steps)
    out["p_final"] = world.p.copy()
    out["v_final"] = world.v.copy()
    out["p_hat_final"] = p_hat_t                       # p_hat(T), before the agents' last update
    if yaw_free:
        out["yaw_fit_held_count"] = sum(a.yaw_held_count for a in agents)
    if world.sensing:
        out["psi_final"] = world.psi.copy()
        out["pair_fallbacks"] = sum(a.links.fallbacks for a in agents)
    out.update(sensing_means(*framework))
    out["rejected_count"] = sum(a.inbox.rejected_total for a in agents)
    out["stale_uses"] = sum(a.inbox.stale_uses for a in agents)
    out["dropped_count"] = net.dropped
    out["silent_reports"] = silent_reports
    out["odometry_missing_count"] = sum(a.odometry_missing_steps for a in agents)
    return out
