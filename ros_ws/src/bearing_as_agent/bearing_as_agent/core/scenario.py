"""Initial conditions and the desired formation (docs/method.md, "Defaults").

Seed s gives the same initial positions and estimates for every graph and every method, so that AS and
CLF-only, and every backend (centralized, distributed, ROS), start run r = s + r from the same state.

Both scale with the number of drones N (docs/method.md, "Defaults at larger N"); for N <= PAPER_N they are the paper's, bit for bit:
- desired formation: N <= 7, N points on a circle of `formation_radius` in the plane z = 0; N > 7, a
  Fibonacci sphere (N points spread evenly over a sphere) whose radius is `formation_radius`, enlarged if
  needed so that EVERY pair of desired positions is at least FORMATION_SPACING * D_s apart (a circle of
  fixed radius would put drones closer than D_s from N = 42 on, and the CBF would fight the formation);
- start box: positions uniform in [0, box * max(1, N / 7)^(1/3)]^3, i.e. the paper's density of drones
  (7 in 4^3 m^3) for every N (a fixed 4 m cube cannot hold 112 drones 0.8 m apart).
"""
from __future__ import annotations

import numpy as np

from .params import Params, ParamError

# The paper's number of drones: up to it the defaults are exactly the paper's.
PAPER_N = 7
# Smallest pairwise spacing of the default formation for N > PAPER_N, in units of D_s.
FORMATION_SPACING = 4.0


def circle_formation(n: int, radius: float) -> np.ndarray:
    """Desired positions p^d (n, 3): n points equally spaced on a circle of `radius` in the plane z = 0."""
    theta = 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(theta), radius * np.sin(theta), np.zeros(n)], axis=1)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n points (n, 3) on the unit sphere: z_k = 1 - (2k + 1) / n, longitude k * pi (3 - sqrt 5) (the golden
    angle), so that each point covers about the same area 4 pi / n."""
    k = np.arange(n)
    z = 1.0 - (2.0 * k + 1.0) / n
    r = np.sqrt(1.0 - z * z)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def formation_shape(n: int) -> np.ndarray:
    """The default formation at unit scale: the unit circle for n <= PAPER_N, else the Fibonacci sphere."""
    return circle_formation(n, 1.0) if n <= PAPER_N else fibonacci_sphere(n)


def min_spacing(points: np.ndarray) -> tuple[float, int, int]:
    """(smallest pairwise distance, i, j) of the points (n, 3), i < j, by a k-d tree (O(n log n))."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) < 2:
        return float("inf"), 0, 0
    d, idx = cKDTree(pts).query(pts, k=2)
    i = int(np.argmin(d[:, 1]))
    j = int(idx[i, 1])
    return float(d[i, 1]), min(i, j), max(i, j)


def default_formation(n: int, radius: float, d_safe: float) -> np.ndarray:
    """The default desired positions p^d (n, 3) (module doc): the paper's circle for n <= PAPER_N, else the
    Fibonacci sphere of radius max(radius, FORMATION_SPACING * d_safe / (its unit-radius smallest spacing))."""
    if n <= PAPER_N:
        return circle_formation(n, radius)
    unit = fibonacci_sphere(n)
    scale = max(float(radius), FORMATION_SPACING * float(d_safe) / min_spacing(unit)[0])
    return scale * unit


def desired_formation(params: Params) -> np.ndarray:
    """default_formation for the run's n, formation_radius and d_safe."""
    return default_formation(params.n, params.formation_radius, params.d_safe)


def check_formation_spacing(p_des: np.ndarray, d_safe: float, what: str = "desired formation") -> None:
    """ParamError (one line) if two desired positions are at most D_s apart: the CBF would then hold the
    drones apart and fight the formation at every step."""
    d, i, j = min_spacing(p_des)
    if not d > d_safe:
        raise ParamError(f"{what}: drones {i} and {j} are {d:.3g} m apart, at or below d_safe = {d_safe:g} m "
                         f"(the CBF would fight the formation); spread the formation or lower --d-safe")


def start_box(params: Params) -> float:
    """Edge of the cube [0, edge]^3 of the initial positions: box * max(1, n / PAPER_N)^(1/3)."""
    return params.box if params.n <= PAPER_N else params.box * (params.n / PAPER_N) ** (1.0 / 3.0)


def initial_conditions(seed: int, params: Params, max_tries: int = 10000) -> tuple[np.ndarray, np.ndarray]:
    """(p0, p_hat0), each (n, 3): positions uniform in [0, start_box]^3 at least `min_init_dist` apart
    (sequential rejection sampling: one uniform draw per try), estimates p_hat0 = p0 + N(0, sigma_hat^2 I)
    per axis. Deterministic in `seed`."""
    rng = np.random.default_rng(seed)
    n = params.n
    box = start_box(params)
    pts = np.empty((n, 3))
    placed = 0
    tries = 0
    d2_min = params.min_init_dist ** 2
    while placed < n:
        tries += 1
        if tries > max_tries:
            raise ParamError(f"cannot place {n} drones {params.min_init_dist} m apart in a "
                             f"{box:g} m cube; enlarge box or lower min_init_dist")
        q = rng.uniform(0.0, box, size=3)
        if _far_from_all(q, pts[:placed], params.min_init_dist, d2_min):
            pts[placed] = q
            placed += 1
    p0 = pts
    p_hat0 = p0 + rng.normal(0.0, params.sigma_hat, size=(n, 3))
    return p0, p_hat0


def _far_from_all(q: np.ndarray, pts: np.ndarray, d_min: float, d2_min: float) -> bool:
    """|q - r| >= d_min for every row r of pts: squared distances for all rows at once; a squared distance
    within 1e-12 of the bound is decided by the plain norm, so the answer is that of the plain test."""
    if len(pts) == 0:
        return True
    diff = pts - q
    d2 = np.einsum("ij,ij->i", diff, diff)
    if np.all(d2 > d2_min * (1 + 1e-12)):
        return True
    if np.any(d2 < d2_min * (1 - 1e-12)):
        return False
    return all(np.linalg.norm(q - r) >= d_min for r in pts)


def batch_initial_conditions(seeds, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Stacked initial conditions (R, n, 3) for a list of seeds."""
    pairs = [initial_conditions(int(s), params) for s in seeds]
    return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])
