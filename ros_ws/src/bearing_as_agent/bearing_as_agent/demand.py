"""Which of a node's publishers someone reads, ROS-free.

Why: in realtime a drone's cmd_vel, estimate and (with every graph neighbour co-hosted) state, and the
simulator's per-drone measurement topics of a batched process, have no reader unless a tool (ros2 topic echo,
`inspect echo`, the recorder, RViz) or a remote neighbour subscribes. Each publish costs rclpy tens of
microseconds even with no reader, and its encoding more; so such a topic is published only while its
publisher has more matched readers than the ones that get the same data another way (`base`).

The count comes from the publisher's matched events (rclpy PublisherEventCallbacks(matched=...): Fast DDS
reports every reader that comes or goes, with the current count), not from polling get_subscription_count:
measured in a composed process of 20 drones at N = 40, one get_subscription_count cost 0.8 ms of CPU (the
middleware's lock, shared with its receive threads), so polling 80 publishers every 0.5 s took a tenth of a
core. The node also seeds the counts by asking once at the moments it checks its links anyway (READY, the
start), so a reader matched before the publisher's events were wired is not missed.
"""
from __future__ import annotations

from typing import Hashable


class Demand:
    """`watch(key, base)`: the publisher `key` is wanted while its matched readers exceed `base`;
    `matched(key, count)`: a matched event's current count (or a count asked for); `wanted(key)`: True for a
    key not watched (lockstep: everything goes out)."""

    def __init__(self):
        self.base: dict[Hashable, int] = {}
        self.state: dict[Hashable, bool] = {}

    def watch(self, key: Hashable, base: int = 0, count: int = 0) -> None:
        self.base[key] = int(base)
        self.matched(key, count)

    def matched(self, key: Hashable, count: int) -> None:
        if key in self.base:
            self.state[key] = int(count) > self.base[key]

    def wanted(self, key: Hashable) -> bool:
        return self.state.get(key, True)
