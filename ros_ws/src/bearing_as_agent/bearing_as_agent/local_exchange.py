"""In-memory exchange of NeighborMessages between the agents of one process (--agents-per-process K > 1),
ROS-free.

Why: a state message to a neighbour in the same process would otherwise make a DDS round trip inside the
process -- serialized on publish, handed by Fast DDS to each local reader, taken by the executor, decoded
(ros_cdr) and converted back to a NeighborMessage: measured, a publish with one local reader costs 3x one
without, and each receive tens of microseconds more. The co-hosted receiver gets the sender's own
NeighborMessage instead (immutable: tuples of floats), exactly as the in-process network of the distributed
backend hands it over (engines/network.py), so lockstep runs are the same numbers for every K. Every state
message still goes out on DDS, for the neighbours in other processes and for tools (`ros2 topic echo`, the
recorder); only the co-hosted neighbours do not subscribe to it.

Deliveries are queued and run one after the other by the first post, not nested: a receiver's round, run by
a delivery, sends its own message, which would otherwise be delivered from inside that round (a recursion as
deep as the chain of co-hosted neighbours). A node still in its own round loop when a message reaches it
leaves it to that loop (agent_node.AgentNode.advance).
"""
from __future__ import annotations

from collections import deque
from typing import Callable, Iterable


class LocalExchange:
    """The drones `ids` of one process: `join(i, receive)` registers drone i's receiver, `receive(sender,
    message)`; `post(sender, message, to)` delivers `message` to the co-hosted drones `to` in the order
    posted (module docstring: why queued)."""

    def __init__(self, ids: Iterable[int]):
        self.ids = frozenset(int(i) for i in ids)
        self.receivers: dict[int, Callable] = {}
        self.queue: deque = deque()
        self.draining = False
        self.delivered = 0

    def hosts(self, j: int) -> bool:
        """Drone j's agent runs in this process (its messages can come in memory)."""
        return int(j) in self.ids

    def local(self, neighbors) -> tuple:
        """The neighbours among `neighbors` that run in this process, in the given order."""
        return tuple(int(j) for j in neighbors if int(j) in self.ids)

    def join(self, i: int, receive: Callable) -> None:
        if int(i) not in self.ids:
            raise ValueError(f"drone {i} does not run in this process (drones {sorted(self.ids)})")
        self.receivers[int(i)] = receive

    def post(self, sender: int, message, to) -> None:
        """Deliver `message` of `sender` to each co-hosted drone of `to` that has joined."""
        if not to:
            return
        self.queue.append((int(sender), message, to))
        if self.draining:
            return
        self.draining = True
        try:
            while self.queue:
                s, m, dest = self.queue.popleft()
                for j in dest:
                    receive = self.receivers.get(j)
                    if receive is not None:
                        self.delivered += 1
                        receive(s, m)
        finally:
            self.draining = False
