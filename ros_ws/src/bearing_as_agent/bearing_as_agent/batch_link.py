"""The ROS end of a composed agent process's batches (batching.py; wiring only): one raw subscription to
/agents/drones_<a>_to_<b>/measurements and one publisher of /agents/drones_<a>_to_<b>/answers, made on one
of the process's nodes (no node of its own: the process's nodes stay those of docs/ros.md)."""
from __future__ import annotations

import time
from struct import error as struct_error

from bearing_as_agent import batching, ros_cdr
from bearing_as_agent import ros_transport as rt


class BatchLink:
    """Carries `port`'s batches on `node`: each received StepBatch is cut into its parts and dispatched to the
    drones' handlers, and the answers go back in StepBatches of the same step (batching.ANSWER_CHUNK: why
    several)."""

    def __init__(self, node, port: batching.BatchPort, ids):
        from bearing_as_msgs.msg import StepBatch

        self.port = port
        self.decode = ros_cdr.DECODERS["StepBatch"]
        self.warnings = rt.Warnings(node.get_logger())
        self.pub = node.create_publisher(StepBatch, rt.group_topic(ids, "answers"), rt.qos_answers(len(ids)))
        self.sub = node.create_subscription(StepBatch, rt.group_topic(ids, "measurements"), self.on_batch,
                                            rt.qos_realtime(), raw=True)
        port.matched = lambda: self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1
        port.send = self.send
        self.stamp = (0, 0, 0)   # (sec, nanosec, step) of the batch being dispatched: its answers' stamp
        self.malformed = 0
        self.batches = 0          # measurement batches dispatched, and the main thread's CPU in them
        self.cpu_s = 0.0

    def on_batch(self, buf) -> None:
        c0 = time.thread_time()
        try:
            msg = self.decode(buf)
            received = batching.parts(msg)
        except (ValueError, struct_error) as exc:
            self.malformed += 1
            self.warnings.warn("batch", f"rejected a measurement batch: {exc} (total {self.malformed})")
            return
        self.stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.step)
        if self.port.dispatch(received):
            self.warnings.warn("part", f"refused parts of a measurement batch (total {self.port.rejected})")
        ids, kinds, parts = self.port.take_answers()
        if parts:
            self.send(ids, kinds, parts)
        self.port.run_later()
        self.batches += 1
        self.cpu_s += time.thread_time() - c0

    def send(self, ids, kinds, parts) -> None:
        """The answers queued so far, in one StepBatch stamped with the measurements' step."""
        sec, nanosec, step = self.stamp
        self.pub.publish(ros_cdr.pack_step_batch(sec, nanosec, rt.WORLD_FRAME, step, ids, kinds, parts))

    def summary(self) -> str:
        """One line for the log: the batches taken and the CPU per batch (what a step costs the process)."""
        per = 1e3 * self.cpu_s / self.batches if self.batches else 0.0
        return (f"batches {self.batches}, {per:.2f} ms of CPU per batch, malformed {self.malformed}, refused parts "
                f"{self.port.rejected}")
