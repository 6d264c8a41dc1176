"""Estimation and formation errors, translation removed; separation and flown acceleration (docs/method.md,
"Metrics")."""
from __future__ import annotations

import numpy as np

from .formation import rotate_z, rotation_sums


def _centered_mean_norm(x: np.ndarray) -> np.ndarray:
    x = x - x.mean(axis=-2, keepdims=True)
    return np.linalg.norm(x, axis=-1).mean(axis=-1)


def estimation_error(p_hat: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(1/N) sum_i |(p_hat_i - p_i) - mean_j (p_hat_j - p_j)|, over (..., N, 3)."""
    return _centered_mean_norm(p_hat - p)


def formation_error(p: np.ndarray, p_des: np.ndarray) -> np.ndarray:
    """(1/N) sum_i |(p_i - p^d_i) - mean_j (p_j - p^d_j)| with true positions."""
    return _centered_mean_norm(p - p_des)


def formation_error_yawfree(p: np.ndarray, p_des: np.ndarray) -> np.ndarray:
    """formation_error after the least-squares rotation about z of the centred desired positions onto the
    centred true ones: (1/N) sum_i |p~_i - R_z(theta) p~^d_i|, theta = argmin sum_i |p~_i - R_z(theta) p~^d_i|^2
    = atan2(B, A) of their rotation sums. A = B = 0 (every theta fits equally) takes theta = 0."""
    p_c = p - p.mean(axis=-2, keepdims=True)
    d_c = p_des - p_des.mean(axis=-2, keepdims=True)
    A, B, _ = rotation_sums(p_c, d_c, scale=False)
    return _centered_mean_norm(p - rotate_z(d_c, np.arctan2(B, A)))


def pair_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of every unordered pair i < j of n drones."""
    return np.triu_indices(n, 1)


def squared_norm(x: np.ndarray) -> np.ndarray:
    """|x|^2 over the last axis, summed x, y, z in order (numpy's sum of three does that; einsum does not
    always), so that the compiled metrics of the engines give the same numbers bit for bit."""
    return (x * x).sum(axis=-1)


def min_pair_distance(p: np.ndarray, pairs) -> np.ndarray:
    """Smallest |p_j - p_i| over the pairs (pair_index), per run: p (..., N, 3) -> (...)."""
    return np.sqrt(squared_norm(p[..., pairs[1], :] - p[..., pairs[0], :]).min(axis=-1))


def peak_speed(u: np.ndarray) -> np.ndarray:
    """max_i |u_i| per run: (..., N, 3) -> (...)."""
    return np.sqrt(squared_norm(u).max(axis=-1))


def flown_acceleration(v_after: np.ndarray, v_before: np.ndarray, dt: float) -> np.ndarray:
    """|v_i(t + dt) - v_i(t)| / dt per drone: (..., N, 3) -> (..., N)."""
    return np.sqrt(squared_norm(v_after - v_before)) / dt
