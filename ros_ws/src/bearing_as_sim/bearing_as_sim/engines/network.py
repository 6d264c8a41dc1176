"""The in-process network of the distributed backend: delivers each message only to the sender's graph
neighbours, for the round that consumes its tag (distributed/protocol.py, the rule the ROS agents follow),
optionally late or never.

A message tagged for global round k is delivered for round k + delay R (`delay` whole control steps late),
or dropped with probability `drop`, independently per (round, directed link), from a generator seeded by
the run's seed. The initial messages (INITIAL_TAG) are the handshake of the run: always delivered at once.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core.graphs import Graph
from bearing_as_agent.core.params import ParamError
from bearing_as_agent.distributed.protocol import INITIAL_TAG, TagBuffer, consumed_tag, round_index


class Network:
    """Lockstep message delivery between graph neighbours with delay (control steps) and drop probability."""

    def __init__(self, graph: Graph, rounds: int, delay: int = 0, drop: float = 0.0, seed: int = 0):
        if not (isinstance(delay, (int, np.integer)) and delay >= 0):
            raise ParamError(f"delay must be a non-negative integer number of steps, got {delay!r}")
        if not (0.0 <= drop < 1.0):
            raise ParamError(f"drop must be a probability in [0, 1), got {drop!r}")
        self.graph, self.R, self.delay, self.drop = graph, int(rounds), int(delay), float(drop)
        self.links = [(i, j) for i in range(graph.n) for j in graph.neighbors[i]]   # sender i -> receiver j
        self.senders = [[i for i, r in self.links if r == j] for j in range(graph.n)]  # ascending, as in links
        self.rng = np.random.default_rng([int(seed), 0xD15]) if drop > 0 else None
        self.boxes = [TagBuffer(j, graph.neighbors[j]) for j in range(graph.n)]   # one per receiver
        self.dropped = 0
        self.delivered = 0

    def handshake(self, messages) -> None:
        """Initial messages (one per agent, in id order): delivered to every neighbour, never dropped."""
        for i, msg in enumerate(messages):
            for j in self.graph.neighbors[i]:
                self.boxes[j].put(INITIAL_TAG, msg)

    def send(self, messages) -> None:
        """The messages of one round (one per agent, in id order)."""
        due, by_tag = [], {}         # a round's messages share one tag: its due tag is computed once
        for m in messages:
            tag = m.tag
            d = by_tag.get(tag)
            if d is None:
                d = by_tag[tag] = consumed_tag(round_index(tag, self.R) + self.delay * self.R, self.R)
            due.append(d)
        if self.rng is None and len(by_tag) == 1:      # every link delivers, all for one round
            (d,) = by_tag.values()
            for box, senders in zip(self.boxes, self.senders):
                box.put_all(d, [messages[i] for i in senders])
            self.delivered += len(self.links)
            return
        keep = None if self.rng is None else (self.rng.random(len(self.links)) >= self.drop).tolist()
        for q, (i, j) in enumerate(self.links):
            if keep is not None and not keep[q]:
                self.dropped += 1
                continue
            self.boxes[j].put(due[i], messages[i])
            self.delivered += 1

    def inboxes(self, k: int) -> list:
        """What each agent receives for global round k (a list of messages per agent)."""
        tag = consumed_tag(k, self.R)
        return [list(box.take(tag).values()) for box in self.boxes]
