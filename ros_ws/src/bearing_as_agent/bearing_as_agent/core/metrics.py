"""Estimation and formation errors, translation removed (docs/method.md, "Metrics")."""
from __future__ import annotations

import numpy as np


def _centered_mean_norm(x: np.ndarray) -> np.ndarray:
    x = x - x.mean(axis=-2, keepdims=True)
    return np.linalg.norm(x, axis=-1).mean(axis=-1)


def estimation_error(p_hat: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(1/N) sum_i |(p_hat_i - p_i) - mean_j (p_hat_j - p_j)|, over (..., N, 3)."""
    return _centered_mean_norm(p_hat - p)


def formation_error(p: np.ndarray, p_des: np.ndarray) -> np.ndarray:
    """(1/N) sum_i |(p_i - p^d_i) - mean_j (p_j - p^d_j)| with true positions."""
    return _centered_mean_norm(p - p_des)
