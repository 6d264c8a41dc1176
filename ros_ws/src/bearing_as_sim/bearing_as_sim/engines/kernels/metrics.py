"""Compiled per-step motion metrics (core.metrics' plain forms): the peak commanded speed, the smallest
pairwise distance and the flown acceleration, which the batched engine and the World take at every step.

Why: each is a handful of small numpy calls (a gather over the pairs, an einsum, a reduction, a square root),
and at the sizes of a single run or of the World (one run, N = 7) their fixed cost per call, not the
arithmetic, is what a step pays: about 30 us per step, a tenth of a single AS run's step. One compiled loop
per quantity writes each number once, with the plain forms' operations in their order (a squared norm summed
x, y, z, core.metrics.squared_norm; the square root after the max, which its monotonicity makes the same
number; the mean as the sum over the drones in order, divided by N): the numbers are equal bit for bit, except
the mean for N > 8, where numpy's reduction sums pairwise (then to 1e-15; tests/unit/test_engines_kernels.py).
The engine's running figures (peak speed, smallest distance, steps below d_safe, peak and summed acceleration,
summed chatter) are updated in the same call (track_motion, accumulate_*): max, min, counts and one addition
each, as the numpy forms do them. Without numba the plain forms run.
"""
from __future__ import annotations

import math

import numpy as np

from bearing_as_agent.core import metrics as MET

from bearing_as_sim.engines.kernels.jit import available, compiled, disable


def _track_motion(p, u, ii, jj, d_safe, speed, dmin, peak, min_distance, below):
    # p, u (R, N, 3); ii, jj (P,) the pairs; speed, dmin (R,) out: max_i |u_i|, min_pairs |p_j - p_i|; then the
    # run's peak speed, smallest distance and steps below d_safe (np.maximum's and np.minimum's rule: NaN wins)
    for r in range(p.shape[0]):
        s = 0.0
        for i in range(u.shape[1]):
            x = u[r, i, 0] * u[r, i, 0] + u[r, i, 1] * u[r, i, 1] + u[r, i, 2] * u[r, i, 2]
            if x > s:
                s = x
        speed[r] = math.sqrt(s)
        m = np.inf
        for q in range(ii.shape[0]):
            a, b = ii[q], jj[q]
            d0 = p[r, b, 0] - p[r, a, 0]
            d1 = p[r, b, 1] - p[r, a, 1]
            d2 = p[r, b, 2] - p[r, a, 2]
            x = d0 * d0 + d1 * d1 + d2 * d2
            if x < m:
                m = x
        dmin[r] = math.sqrt(m)
        s, m = speed[r], dmin[r]
        if s > peak[r] or s != s:
            peak[r] = s
        if m < min_distance[r] or m != m:
            min_distance[r] = m
        if m < d_safe:
            below[r] += 1


def _difference_into(a, b, scale, chatter, acc1, acc2):
    # a, b (R, N, 3): per run max_i and mean_i of |a_i - b_i| / scale (scale = dt for the acceleration), added
    # up: chatter: acc1 += max; else acc1 = max(acc1, max) (NaN wins), acc2 += mean
    n = a.shape[1]
    for r in range(a.shape[0]):
        hi = 0.0
        total = 0.0
        for i in range(n):
            d0 = a[r, i, 0] - b[r, i, 0]
            d1 = a[r, i, 1] - b[r, i, 1]
            d2 = a[r, i, 2] - b[r, i, 2]
            x = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / scale
            if x > hi or i == 0:
                hi = x
            total += x
        if chatter:
            acc1[r] += hi
        else:
            if hi > acc1[r] or hi != hi:
                acc1[r] = hi
            acc2[r] += total / n


def track_motion(p: np.ndarray, u: np.ndarray, pairs, d_safe: float, peak: np.ndarray, min_distance: np.ndarray,
                 below: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """speed_and_separation, and in place peak = max(peak, speed), min_distance = min(min_distance, dmin),
    below += dmin < d_safe (the engine's per-step motion record, one call)."""
    kernel = compiled(_track_motion) if available() else None
    if kernel is None or p.dtype != np.float64 or u.dtype != np.float64 or below.dtype != np.int64:
        return track_motion_numpy(p, u, pairs, d_safe, peak, min_distance, below)
    speed, dmin = np.empty(p.shape[0]), np.empty(p.shape[0])
    kernel(p, u, pairs[0], pairs[1], float(d_safe), speed, dmin, peak, min_distance, below)
    return speed, dmin


def track_motion_numpy(p, u, pairs, d_safe, peak, min_distance, below):
    """The plain form of track_motion."""
    speed, dmin = speed_and_separation_numpy(p, u, pairs)
    np.maximum(peak, speed, out=peak)
    np.minimum(min_distance, dmin, out=min_distance)
    below += dmin < d_safe
    return speed, dmin


def accumulate_acceleration(v_after, v_before, dt: float, peak: np.ndarray, total: np.ndarray) -> None:
    """peak = max(peak, max_i |dv_i| / dt), total += mean_i |dv_i| / dt in place (difference_stats' numbers)."""
    kernel = compiled(_difference_into) if available() else None
    if kernel is None or v_after.dtype != np.float64 or v_before.dtype != np.float64:
        accumulate_acceleration_numpy(v_after, v_before, dt, peak, total)
        return
    kernel(v_after, v_before, float(dt), False, peak, total)


def accumulate_acceleration_numpy(v_after, v_before, dt, peak, total) -> None:
    """The plain form of accumulate_acceleration."""
    hi, mean = difference_stats_numpy(v_after, v_before, dt)
    np.maximum(peak, hi, out=peak)
    total += mean


def accumulate_chatter(u, u_last, total: np.ndarray) -> None:
    """total += max_i |u_i - u_last_i| in place (difference_stats' peak with dt = 1)."""
    kernel = compiled(_difference_into) if available() else None
    if kernel is None or u.dtype != np.float64 or u_last.dtype != np.float64:
        accumulate_chatter_numpy(u, u_last, total)
        return
    kernel(u, u_last, 1.0, True, total, total)


def accumulate_chatter_numpy(u, u_last, total) -> None:
    """The plain form of accumulate_chatter."""
    total += difference_stats_numpy(u, u_last)[0]


def speed_and_separation(p: np.ndarray, u: np.ndarray, pairs) -> tuple[np.ndarray, np.ndarray]:
    """(max_i |u_i| (R,), min_pair_distance (R,)) of a batch p, u (R, N, 3); pairs: core.metrics.pair_index."""
    R = p.shape[0]
    return track_motion(p, u, pairs, 0.0, np.zeros(R), np.zeros(R), np.zeros(R, dtype=np.int64))


def speed_and_separation_numpy(p, u, pairs):
    """The plain forms of speed_and_separation."""
    return MET.peak_speed(u), MET.min_pair_distance(p, pairs)


def difference_stats(a: np.ndarray, b: np.ndarray, dt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(max_i, mean_i) per run of |a_i - b_i| / dt, a, b (R, N, 3): with dt the flown acceleration's
    (core.metrics.flown_acceleration); with dt = 1 the command's change (the chatter's)."""
    kernel = compiled(_difference_into) if available() else None
    if kernel is None or a.dtype != np.float64 or b.dtype != np.float64:
        return difference_stats_numpy(a, b, dt)
    peak, mean = np.full(a.shape[0], -np.inf), np.zeros(a.shape[0])   # max(-inf, x) = x, 0 + x = x
    kernel(a, b, float(dt), False, peak, mean)
    return peak, mean


def difference_stats_numpy(a, b, dt: float = 1.0):
    """The plain forms of difference_stats."""
    x = MET.flown_acceleration(a, b, dt)
    return x.max(axis=-1), x.mean(axis=-1)


def warm_up() -> None:
    """Compile (or load from numba's cache) before worker processes fork."""
    if available():
        try:
            x = np.zeros((1, 2, 3))
            speed_and_separation(x, x, MET.pair_index(2))
            difference_stats(x, x, 0.01)
            track_motion(x, x, MET.pair_index(2), 0.3, np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64))
            accumulate_acceleration(x, x, 0.01, np.zeros(1), np.zeros(1))
            accumulate_chatter(x, x, np.zeros(1))
        except Exception as e:  # noqa: BLE001 - a numba that cannot compile: numpy forms instead
            disable(e)
