"""Initial conditions and the desired formation (docs/method.md, "Defaults").

Seed s gives the same initial positions and estimates for every graph and every method, so that AS and
CLF-only, and every backend (centralized, distributed, ROS), start run r = s + r from the same state.
"""
from __future__ import annotations

import numpy as np

from .params import Params, ParamError


def circle_formation(n: int, radius: float) -> np.ndarray:
    """Desired positions p^d (n, 3): n points equally spaced on a circle of `radius` in the plane z = 0."""
    theta = 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(theta), radius * np.sin(theta), np.zeros(n)], axis=1)


def initial_conditions(seed: int, params: Params, max_tries: int = 10000) -> tuple[np.ndarray, np.ndarray]:
    """(p0, p_hat0), each (n, 3): positions uniform in [0, box]^3 at least `min_init_dist` apart,
    estimates p_hat0 = p0 + N(0, sigma_hat^2 I) per axis. Deterministic in `seed`."""
    rng = np.random.default_rng(seed)
    n = params.n
    pts: list[np.ndarray] = []
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > max_tries:
            raise ParamError(f"cannot place {n} drones {params.min_init_dist} m apart in a "
                             f"{params.box} m cube; enlarge box or lower min_init_dist")
        q = rng.uniform(0.0, params.box, size=3)
        if all(np.linalg.norm(q - r) >= params.min_init_dist for r in pts):
            pts.append(q)
    p0 = np.array(pts)
    p_hat0 = p0 + rng.normal(0.0, params.sigma_hat, size=(n, 3))
    return p0, p_hat0


def batch_initial_conditions(seeds, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Stacked initial conditions (R, n, 3) for a list of seeds."""
    pairs = [initial_conditions(int(s), params) for s in seeds]
    return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])
