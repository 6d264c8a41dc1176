"""What the simulator node writes at the end of a run (ROS-free): `<out_dir>/series.npz` (the recorded time
series, engines.record), `<out_dir>/trajectory.npz` (positions, estimates and headings at the recorded
steps, and the camera, for `animate`) and `<out_dir>/sim_result.json` (the run's outcome and statistics);
the bringup turns them into summary.json. Written also after a fault or SIGINT/SIGTERM, with what was simulated so far."""
from __future__ import annotations

import json
import os

import numpy as np

from bearing_as_sim.ros import latency as lat

FINAL_KEYS = ("lambda4", "lambda5", "estimation_error", "formation_error", "formation_error_yawfree")


class Results:
    """The recorded series of one run (`record`, an engines.record.Recorder) and the state at its last
    recorded step."""

    def __init__(self, record, steps_total: int, dt: float):
        self.record = record
        self.steps_total = int(steps_total)
        self.dt = float(dt)
        self.p_final = self.p_hat_final = None
        self.traj_t: list[float] = []
        self.traj_p: list[np.ndarray] = []
        self.traj_p_hat: list[np.ndarray] = []
        self.traj_psi: list[np.ndarray] = []
        self.camera = (360.0, 0.0)   # (fov [deg], sensing_range [m]) of the world, set at the first step

    def step(self, t: int, cmds: np.ndarray, world, p_hat: np.ndarray, lambda4_hat: np.ndarray) -> dict | None:
        """Step t is closed with commands u(t): its speed counts for the peak; at a recorded step the exact
        metrics of (p(t), p_hat(t)) are recorded and returned (None otherwise)."""
        self.record.speed(cmds)
        if not self.record.wants(t, self.steps_total):
            return None
        m = world.metrics(p_hat)
        self.record.add(t * self.dt, m, lambda4_hat)
        self.p_final, self.p_hat_final = world.p.copy(), p_hat.copy()
        self.traj_t.append(t * self.dt)
        self.traj_p.append(self.p_final)
        self.traj_p_hat.append(self.p_hat_final)
        self.traj_psi.append(np.array(world.psi, dtype=float))
        self.camera = (float(world.params.fov), float(world.params.sensing_range))
        return m

    def final(self, world, p_hat: np.ndarray) -> dict:
        """The metrics and positions (p_final, p_hat_final) of the last recorded step (t = T after a completed
        run), or of the world now if nothing was recorded; peak_speed over every step."""
        rows = self.record.arrays()
        last = {k: rows[k][-1] for k in FINAL_KEYS} if rows["t"].size else world.metrics(p_hat)
        out = {k: float(last[k]) for k in FINAL_KEYS}
        out["peak_speed"] = float(self.record.peak_speed)
        # the separation over every state flown so far (World: t = 0 .. now), not only the recorded ones
        out["min_distance"], out["below_ds_steps"] = float(world.min_distance), int(world.below_ds_steps)
        out["flown_speed_peak"], out["accel_peak"] = float(world.speed_peak), float(world.accel_peak)
        out.update(self.record.sensing_means())
        out["p_final"] = world.p if self.p_final is None else self.p_final
        out["p_hat_final"] = p_hat if self.p_hat_final is None else self.p_hat_final
        return out

    def write(self, out_dir: str, result: dict) -> None:
        """series.npz, then sim_result.json (atomically: the bringup may read it as soon as it exists)."""
        os.makedirs(out_dir, exist_ok=True)
        self.record.save(os.path.join(out_dir, "series.npz"))
        self.save_trajectory(os.path.join(out_dir, "trajectory.npz"))
        tmp = os.path.join(out_dir, "sim_result.json.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
        os.replace(tmp, os.path.join(out_dir, "sim_result.json"))


    def save_trajectory(self, path: str) -> None:
        """t [s] (T,), p and p_hat [m] (T, N, 3), the headings psi [rad] (T, N) at the recorded steps, and the
        camera: fov [deg] and sensing_range [m] (0: unlimited) as scalars; float32 positions (0.1 mm is plenty
        for a picture) keep a 60 s run of 7 drones near 100 kB."""
        shape = (0, self.record.n, 3)
        p = np.asarray(self.traj_p, dtype=np.float32) if self.traj_p else np.zeros(shape, np.float32)
        p_hat = np.asarray(self.traj_p_hat, dtype=np.float32) if self.traj_p_hat else np.zeros(shape, np.float32)
        psi = np.asarray(self.traj_psi, dtype=np.float32) if self.traj_psi else np.zeros(shape[:2], np.float32)
        np.savez_compressed(path, t=np.asarray(self.traj_t, dtype=float), p=p, p_hat=p_hat, psi=psi,
                            fov=self.camera[0], sensing_range=self.camera[1])


def run_outcome(*, step: int, steps_total: int, dt: float, wall: float, final: dict) -> dict:
    """What every transport's run reports in sim_result.json (the ROS simulator's and the bringup's
    in-process one): steps and times, and the final values of `final` (the keys of Results.final()); the
    separation: min_distance [m], the smallest pairwise distance of every state of the run, and
    below_ds_steps, the states with a pair closer than d_safe; what was flown: flown_speed_peak [m/s] and
    accel_peak [m/s^2], the peaks of the vehicle's speed and of its acceleration over the steps."""
    return {
        "steps": int(step), "steps_planned": int(steps_total),
        "sim_time_s": step * dt, "wall_time_s": wall,
        "steps_per_s": (step / wall) if wall > 0 else None,
        "lambda4_final": final["lambda4"], "lambda5_final": final["lambda5"],
        "estimation_error_final": final["estimation_error"],
        "formation_error_final": final["formation_error"],
        "formation_error_yawfree_final": final["formation_error_yawfree"],
        "peak_speed": final["peak_speed"],
        "min_distance": final["min_distance"], "below_ds_steps": final["below_ds_steps"],
        "flown_speed_peak": final["flown_speed_peak"], "accel_peak": final["accel_peak"],
        "sensing_edges_mean": final["sensing_edges_mean"], "rigid_fraction": final["rigid_fraction"],
        "p_final": np.asarray(final["p_final"]).tolist(),
        "p_hat_final": np.asarray(final["p_hat_final"]).tolist(),
    }


def sim_result(*, run: dict, step: int, steps_total: int, dt: float, wall: float, final: dict, rejected, missed,
               missed_steps, latency_s, tick_late_s, sim_overruns: int, lambda4_hat, odometry_missing) -> dict:
    """The content of sim_result.json. `run`: status, error, fault and the configuration (mode, method, n,
    graph, edges, rate_hz, dt, rounds), in that order; `final`: Results.final(); the rest are the run's
    counts (per drone: rejected messages, missed deadlines, steps without odometry) and samples (seconds)."""
    n = len(rejected)
    missed = np.asarray(missed)
    return {
        **run,
        **run_outcome(step=step, steps_total=steps_total, dt=dt, wall=wall, final=final),
        "rejected_messages": int(np.sum(rejected)),
        "rejected_by_drone": [int(v) for v in rejected],
        "odometry_missing": int(np.sum(odometry_missing)),
        "odometry_missing_by_drone": [int(v) for v in odometry_missing],
        "missed_deadlines": int(missed.sum()),
        "missed_by_drone": [int(v) for v in missed],
        "missed_deadline_rate": float(missed.sum() / max(1, n * step)),
        "missed_steps_histogram_s": lat.histogram(missed_steps, dt),
        "latency_ms": lat.stats(np.asarray(latency_s) * 1e3),
        "tick_lateness_ms": lat.stats(np.asarray(tick_late_s) * 1e3),
        "sim_overruns": sim_overruns,
        "lambda4_hat_final": [None if not np.isfinite(v) else float(v) for v in lambda4_hat],
    }


KEEP_UP_MISSED = 0.01        # a realtime run keeps up below 1 % missed deadlines (docs/performance.md)
SIM_BEHIND_OVERRUNS = 0.01   # the simulator was behind when over 1 % of its ticks overran


def keep_up_verdict(summary: dict) -> str | None:
    """One line for a realtime run that could not keep up (missed-deadline rate >= 1 %, or the simulator's
    own ticks overran in over 1 % of the steps), naming which part was behind; None when it kept up or the
    run was not realtime. The simulator is behind when its overruns exceed 1 % of the steps (it could not
    even send the steps on time); otherwise the agents are (they answered late)."""
    if summary.get("mode") != "realtime":
        return None
    steps = max(1, int(summary.get("steps") or 0))
    rate = float(summary.get("missed_deadline_rate") or 0.0)
    overruns = int(summary.get("sim_overruns") or 0)
    sim_behind = overruns / steps > SIM_BEHIND_OVERRUNS
    if rate < KEEP_UP_MISSED and not sim_behind:
        return None
    part = (f"the simulator ({overruns} of {steps} ticks overran)" if sim_behind else
            "the agents (their answers came after the deadline)")
    return (f"realtime: could not keep up at {1.0 / float(summary['dt']):g} Hz: {100.0 * rate:.1f} % of "
            f"deadlines missed; behind: {part}")
