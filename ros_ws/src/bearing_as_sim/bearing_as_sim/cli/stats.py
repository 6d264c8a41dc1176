"""The experiment's statistics: per (graph, method), the mean and sample standard deviation across runs of
the per-run scalars, in the {"mean", "std"} layout of summary.json."""
from __future__ import annotations

import numpy as np

# The four statistics that summary.json must carry for each (graph, method); "std" is the sample std.
REQUIRED_STATS = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed")
# Extra per-run scalars reported when the backend provides them (same {"mean", "std"} layout).
EXTRA_STATS = ("formation_error_yawfree_final", "cbf_active_fraction", "cbf_infeasible_count", "tie_fraction",
               "chatter", "over_u_max_fraction", "over_u_max_peak", "yaw_fit_held_count",
               # separation over the run (every state t = 0..T) and the flown acceleration (docs/method.md,
               # "Vehicle models")
               "min_distance", "below_ds_steps", "accel_peak", "accel_mean",
               # limited sensing only (docs/method.md, "Sensing constraints"): over the recorded times
               "sensing_edges_mean", "rigid_fraction")


def stat(x) -> dict:
    """{"mean", "std"} across runs; std is the sample standard deviation (ddof = 1), null for one run."""
    x = np.asarray(x, dtype=float).ravel()
    mean = float(np.mean(x))
    std = float(np.std(x, ddof=1)) if x.size > 1 else None
    return {"mean": _finite_or_none(mean), "std": _finite_or_none(std)}


def _finite_or_none(v):
    return None if v is None or not np.isfinite(v) else v


def summarize(res: dict) -> dict:
    """One (graph, method) entry M of summary.json."""
    m = {"runs": int(np.asarray(res["lambda4_final"]).shape[0])}
    for key in REQUIRED_STATS:
        m[key] = stat(res[key])
    for key in EXTRA_STATS:
        if key in res:
            m[key] = stat(res[key])
    return m


def summarize_all(results: dict) -> dict:
    """{graph: {method: M}} from {graph: {method: result dict}}."""
    return {g: {m: summarize(r) for m, r in by.items()} for g, by in results.items()}
