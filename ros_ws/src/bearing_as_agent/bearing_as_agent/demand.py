"""Which of a node's publishers someone reads, looked at periodically, ROS-free.

Why: in realtime a drone's cmd_vel, estimate and (with every graph neighbour co-hosted) state, and the
simulator's per-drone measurement topics of a batched process, have no reader unless a tool (ros2 topic echo,
`inspect echo`, the recorder, RViz) or a remote neighbour subscribes. Each publish costs rclpy tens of
microseconds even with no reader, and its encoding more; so such a topic is published only while its
publisher has more matched readers than the ones that get the same data another way (`base`). The count is
asked every `period` s (0.5 s), not per message: get_subscription_count itself costs microseconds, and a
subscriber that appears is served within the period.
"""
from __future__ import annotations

import math
from typing import Callable, Hashable

PERIOD_S = 0.5


class Demand:
    """`watch(key, count, base)`: the publisher `key` is wanted while `count()` (its matched readers) exceeds
    `base`; `refresh(now)` asks every count once `period` s have passed since the last time (`force`: now);
    `wanted(key)` is the answer of the last refresh (True before the first one)."""

    def __init__(self, period: float = PERIOD_S):
        self.period = float(period)
        self.next = -math.inf
        self.counts: dict[Hashable, tuple[Callable[[], int], int]] = {}
        self.state: dict[Hashable, bool] = {}

    def watch(self, key: Hashable, count: Callable[[], int], base: int = 0) -> None:
        self.counts[key] = (count, int(base))
        self.state[key] = True

    def refresh(self, now: float, force: bool = False) -> None:
        if not force and now < self.next:
            return
        self.next = now + self.period
        for key, (count, base) in self.counts.items():
            self.state[key] = count() > base

    def wanted(self, key: Hashable) -> bool:
        return self.state.get(key, True)
