"""Gaussian bearing noise: per-run generators, so a run's noise does not depend on the batch it is in, and
the centralized run and the World of the same seed see the same noise stream."""
from __future__ import annotations

import numpy as np

_NOISE_CHUNK = 500   # steps of noise drawn at once


class BearingNoise:
    """Per-run Gaussian bearing noise, drawn from each run's own generator (so a run's noise does not depend
    on the batch it is in), for all N(N-1)/2 pairs, in chunks of steps."""

    def __init__(self, seeds, n, edges, sigma):
        self.rngs = [np.random.default_rng([int(s), 0xBEA5]) for s in seeds]
        pairs = {(i, j): k for k, (i, j) in enumerate((i, j) for i in range(n) for j in range(i + 1, n))}
        self.cols = np.array([pairs[(int(i), int(j))] for i, j in edges])
        self.P = len(pairs)
        self.sigma = sigma
        self.buf, self.start = None, -1

    def apply(self, beta, step):
        if self.buf is None or step >= self.start + _NOISE_CHUNK:
            self.start = step
            self.buf = np.stack([g.standard_normal((_NOISE_CHUNK, self.P, 3)) for g in self.rngs], axis=1)
        xi = self.buf[step - self.start][:, self.cols]
        xi = xi - beta * np.sum(beta * xi, axis=-1, keepdims=True)
        bm = beta + self.sigma * xi
        return bm / np.linalg.norm(bm, axis=-1, keepdims=True)
