"""Whether a benchmark's figure may be judged against its target: only on a quiet machine.

Why: on these 2-core machines other jobs share the cores, and a figure taken at a load average above 2 (more
runnable work than cores) says what the load did, not what the code costs. The benches print the load at the
start and at the end, and call a target "met" or "missed" only when the start was quiet.
"""
from __future__ import annotations

import os

QUIET_LOAD = 2.0   # 1-minute load average at the start above which no figure is judged


def load_average() -> float:
    """The 1-minute load average (nan where the platform has none)."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return float("nan")


def verdict(met: bool | None, load_at_start: float) -> str:
    """`met` / `missed` on a quiet machine; `not judged (...)` when the start was loaded (or unknown), and
    `not measured` when there is no figure (met is None)."""
    if met is None:
        return "not measured"
    if not load_at_start <= QUIET_LOAD:
        return f"not judged (load average {load_at_start:.2f} at the start, above {QUIET_LOAD:g})"
    return "met" if met else "missed"
