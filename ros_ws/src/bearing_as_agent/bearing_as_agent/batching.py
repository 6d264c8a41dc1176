"""Per-process batching of a realtime step's messages (composed agent processes, --agents-per-process K > 1),
ROS-free.

Why: rclpy's and Fast DDS's cost is per message (a publish, a take, an executor dispatch: tens of
microseconds each), not per byte. Per drone and step the simulator sends three measurement messages
(odometry, bearings, proximity) and the agent answers one StepDone: 4K messages per step for a process of K
drones. Batched, the simulator sends that process one StepBatch per step with its drones' measurements and
the process answers with a few StepBatches of its drones' StepDone (ANSWER_CHUNK), each part the complete
serialized message
that would otherwise go out on the drone's own topic (with its signature under --auth), so the receiver
decodes and audits each part exactly as if it came on that topic. Lockstep runs never batch (their
messages, order and QoS stay those that make them equal the in-process backend); a process of one drone
never batches (the per-drone interface of docs/ros.md, "A real vehicle"); BEARING_AS_BATCH=0 (a developer aid
for A/B measurements, in the environment of every process of the run) turns it off.
"""
from __future__ import annotations

import os
from typing import Callable, Iterable

# the kinds of parts: the constants of bearing_as_msgs/StepBatch (tested equal)
BEARINGS, PROXIMITY, ODOMETRY, STEP_DONE = 0, 1, 2, 3
MEASUREMENT_KINDS = (BEARINGS, PROXIMITY, ODOMETRY)
# A process's answers go out in batches of at most this many, as its drones answer, not in one at the end:
# each deadline is a drone's own, and the process serves its drones one after the other, so one batch of all
# K would make every answer as late as the last (measured at N = 40, K = 20 on a loaded machine: 81 % of
# deadlines missed with one answer batch, against 55 % with one message per drone). A few messages per step
# keep most of the saving.
ANSWER_CHUNK = 5


def batches(ids, mode: str) -> bool:
    """Whether the process of drones `ids` exchanges its realtime messages with the simulator in batches: in
    realtime, with more than one drone, unless BEARING_AS_BATCH=0. The one rule both ends apply."""
    return mode == "realtime" and len(tuple(ids)) > 1 and os.environ.get("BEARING_AS_BATCH") != "0"


def parts(msg) -> list[tuple[int, int, bytes]]:
    """A decoded StepBatch (ros_cdr.step_batch) -> [(drone, kind, bytes of the part)]. Raises ValueError when
    the lists disagree in length or the sizes do not add up to the data (a malformed batch is rejected
    whole)."""
    ids, kinds, sizes, data = msg.ids, msg.kinds, msg.sizes, msg.data
    if not len(ids) == len(kinds) == len(sizes):
        raise ValueError(f"{len(ids)} ids, {len(kinds)} kinds and {len(sizes)} sizes")
    if sum(sizes) != len(data):
        raise ValueError(f"part sizes add up to {sum(sizes)} bytes, the data has {len(data)}")
    out, p = [], 0
    for i, k, s in zip(ids, kinds, sizes):
        out.append((int(i), int(k), bytes(data[p:p + s])))
        p += s
    return out


class Outbox:
    """The parts of one batch being built: `add(drone, kind, part)`, then `take()` -> (ids, kinds, parts) and
    empty again."""

    __slots__ = ("ids", "kinds", "parts")

    def __init__(self):
        self.ids, self.kinds, self.parts = [], [], []

    def __len__(self) -> int:
        return len(self.parts)

    def add(self, drone: int, kind: int, part: bytes) -> None:
        self.ids.append(int(drone))
        self.kinds.append(int(kind))
        self.parts.append(part)

    def take(self) -> tuple[list, list, list]:
        out = (self.ids, self.kinds, self.parts)
        self.ids, self.kinds, self.parts = [], [], []
        return out


class BatchPort:
    """An agent process's end of the batches (module docstring): its drones `ids` join with a handler per
    kind of measurement (`join(i, {kind: handler(part)})`: each handler decodes and audits the part as its
    own topic's subscription would); `dispatch(parts)` hands every part of a received batch to its drone's
    handler; the drones' answers queue up (`answer(i, part)`) and `take_answers()` empties the queue for the
    StepBatch the process sends back, which `send(ids, kinds, parts)` (set by the node that carries the
    batches) does as soon as ANSWER_CHUNK answers are queued, and the carrier at the end of each dispatch.
    `matched` (set by that node too) says whether both batch topics are matched; until it is set, False.
    `later(work)` queues work for after the batch (`run_later`)."""

    def __init__(self, ids: Iterable[int]):
        self.ids = frozenset(int(i) for i in ids)
        self.handlers: dict[int, dict[int, Callable]] = {}
        self.outbox = Outbox()
        self.rejected = 0           # parts for a drone or of a kind this process does not take
        self.matched: Callable[[], bool] = lambda: False
        self.send: Callable | None = None
        self.deferred: list[Callable[[], None]] = []
        self.dispatching = False

    def join(self, i: int, handlers: dict) -> None:
        if int(i) not in self.ids:
            raise ValueError(f"drone {i} does not run in this process (drones {sorted(self.ids)})")
        self.handlers[int(i)] = dict(handlers)

    @property
    def members(self) -> list[int]:
        return sorted(self.handlers)

    def dispatch(self, received) -> int:
        """Hand each (drone, kind, part) to its handler, in order; returns the parts refused (a drone not of
        this process, or a kind it does not take)."""
        refused = 0
        self.dispatching = True
        try:
            for i, kind, part in received:
                handler = self.handlers.get(i, {}).get(kind)
                if handler is None:
                    refused += 1
                    continue
                handler(part)
        finally:
            self.dispatching = False
        self.rejected += refused
        return refused

    def answer(self, i: int, part: bytes) -> None:
        self.outbox.add(i, STEP_DONE, part)
        if self.send is not None and len(self.outbox) >= ANSWER_CHUNK:
            self.send(*self.outbox.take())

    def take_answers(self) -> tuple[list, list, list]:
        return self.outbox.take()

    def later(self, work: Callable[[], None]) -> None:
        """Queue `work` for after the batch being dispatched (`run_later`, by the carrier once the last answers
        are out); outside a dispatch (the initial messages before READY) it runs at once. For what no deadline
        of this step waits for, the drones' states to the other processes' neighbours (they read them at
        their next step): published in between, each (~55 us of CPU, a wake-up of the reader) delayed the
        answers of every drone after it in the batch."""
        if not self.dispatching:
            return work()
        self.deferred.append(work)

    def run_later(self) -> None:
        work, self.deferred = self.deferred, []
        for w in work:
            w()
