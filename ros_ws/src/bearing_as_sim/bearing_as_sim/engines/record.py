"""Time series of one simulated run, as the simulator node records it (the layout of `simulate`'s result for
one run, 1-D arrays): engines.contract.SERIES_KEYS. The sensing framework's series (sensing_edges,
sensing_rigid) are recorded with every sensor, for the summary's means, but saved to series.npz only with the
sensing model: the files of the default path are those of the in-process backend, key for key."""
from __future__ import annotations

import numpy as np

from bearing_as_sim.engines.contract import SERIES_KEYS as KEYS, is_record_step, sensing_means

SENSING_KEYS = ("sensing_edges", "sensing_rigid")


class Recorder:
    def __init__(self, n: int, record_every: int = 1, sensing: bool = False):
        self.n = n
        self.record_every = int(record_every)
        self.sensing = bool(sensing)
        self.rows: list[tuple] = []
        self.peak_speed = 0.0      # max over drones and over every step (not only recorded ones)
        self.last_speed = 0.0      # max_i |u_i| of the latest step

    def wants(self, step: int, total: int) -> bool:
        return is_record_step(step, total, self.record_every)

    def speed(self, cmds: np.ndarray) -> None:
        self.last_speed = float(np.max(np.linalg.norm(cmds, axis=1))) if len(cmds) else 0.0
        self.peak_speed = max(self.peak_speed, self.last_speed)

    def add(self, t: float, metrics: dict, lambda4_hat: np.ndarray) -> None:
        # plain mean over drones, as distributed_backend records it (NaN if a drone has no estimate)
        self.rows.append((t, metrics["lambda4"], metrics["lambda5"], metrics["estimation_error"],
                          metrics["formation_error"], self.last_speed, float(np.mean(lambda4_hat)),
                          metrics["formation_error_yawfree"], metrics["min_pair_distance"],
                          float(metrics["sensing_edges"]), float(metrics["sensing_rigid"])))

    def arrays(self) -> dict:
        a = np.asarray(self.rows, dtype=float).reshape(-1, len(KEYS))
        return {k: a[:, c] for c, k in enumerate(KEYS)}

    def sensing_means(self) -> dict:
        """{"sensing_edges_mean", "rigid_fraction"} over the recorded steps (engines.contract.sensing_means)."""
        rows = self.arrays()
        return sensing_means(rows["sensing_edges"], rows["sensing_rigid"])

    def save(self, path: str) -> None:
        rows = self.arrays()
        np.savez(path, **{k: v for k, v in rows.items() if self.sensing or k not in SENSING_KEYS})

