"""Whether a benchmark's figure may be judged against its target: only on a quiet machine.

Why: on these 2-core machines other jobs share the cores, and a figure taken at a load average above 2 (more
runnable work than cores) says what the load did, not what the code costs. The benches print the load at the
start and at the end, and call a target "met" or "missed" only when the start was quiet.
"""
from __future__ import annotations

import os
import time
from typing import Callable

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


def settle(max_s: float, say: Callable[[str], None] = print, load: Callable[[], float] = load_average,
           sleep: Callable[[float], None] = time.sleep, clock: Callable[[], float] = time.monotonic,
           poll_s: float = 5.0) -> float:
    """Wait until the 1-minute load average is at most QUIET_LOAD, for at most `max_s` seconds; returns the
    load it ended at. Why: a bench's own earlier run (40 processes) keeps the 1-minute average above 2 for a
    minute or two after it ended, so the next run would start "loaded" by a machine that is idle by then."""
    now = load()
    if not now > QUIET_LOAD or max_s <= 0:
        return now
    t0 = clock()
    say(f"waiting up to {max_s:g} s for the load average ({now:.2f}) to fall to {QUIET_LOAD:g}")
    while now > QUIET_LOAD and clock() - t0 < max_s:
        sleep(min(poll_s, max(0.0, max_s - (clock() - t0))))
        now = load()
    return now
