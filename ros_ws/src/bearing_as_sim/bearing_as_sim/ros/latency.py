"""Timing statistics of a run of the simulator node (ROS-free): answer latency, and the summaries written
into sim_result.json (`stats` of a sample in ms, `histogram` of the steps with a missed deadline)."""
from __future__ import annotations

import numpy as np


class Latency:
    """Seconds from publishing step t's measurements to each StepDone(t).

    `late_window`: how many of the last closed steps still count a late answer (realtime: a late answer is a
    missed deadline, but its latency is part of the picture); 0 counts only answers to the step being
    waited for (lockstep)."""

    def __init__(self, late_window: int = 0):
        self.late_window = int(late_window)
        self.published: dict[int, float] = {}   # step -> wall time its measurements went out
        self.samples: list[float] = []

    def sent(self, step: int, now: float) -> None:
        self.published[step] = now

    def step(self, step: int, now: float, due: int, used: bool) -> None:
        """An answer to `step` arrived at `now` while step `due` is waited for; `used`: it was taken as the
        drone's answer to `due` (a repeated or early answer counts nowhere)."""
        if used:
            self.samples.append(now - self.published.get(step, now))
        elif self.late_window and step < due and step in self.published:
            self.samples.append(now - self.published[step])

    def closed(self, step: int) -> None:
        """Step `step` is closed: forget the publish times no late answer will need."""
        first = step - self.late_window + 1
        self.published = {k: v for k, v in self.published.items() if k >= first}


def stats(ms) -> dict:
    """count, mean, p50, p99 and max of a sample (None for an empty one)."""
    ms = np.asarray(ms, dtype=float)
    if ms.size == 0:
        return {"count": 0, "mean": None, "p50": None, "p99": None, "max": None}
    return {"count": int(ms.size), "mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def histogram(steps, dt: float) -> dict:
    """{second of sim time: number of steps with a missed answer} (where in the run deadlines slip)."""
    out: dict = {}
    for k in steps:
        sec = int(k * dt)
        out[sec] = out.get(sec, 0) + 1
    return out
