"""ROS 2 recorder node of `bringup --record`: wiring around recorder.BagWriter.

Parameters: `bag_dir`, `record_topics` (comma-separated), `record_min_free_mb`, `status_file` (a JSON written
at the end: messages stored per topic, the error if the recording stopped early), `n` (drones: their
step_done answers drive the progress below).

Like `ros2 bag record`, it subscribes to a topic once a publisher of it is known, with the publishers'
offered QoS (reliable only if every publisher is; transient-local likewise) and a deep reader history, and
stores each message's serialized bytes (rclpy `raw=True`) with its receive time.

Handshake (/recorder/progress, std_msgs/Int64): -1 once it has subscribed to every recorded topic; then,
after each step t, t once the step_done answers of all n drones for step t are stored. The simulator does
not start before -1 and, in lockstep, does not publish step t+1 while the recorder is more than a few steps
behind (sim_node.RECORD_WINDOW), so no publisher's history overflows: nothing reliable is lost.

Stop: on SIGINT/SIGTERM it keeps taking messages until none arrived for DRAIN_IDLE_S (the bringup stops it
after every other node), then closes the bag.
"""
from __future__ import annotations

import importlib
import json
import os
import signal
import sys
import time

from rclpy.node import Node

from bearing_as_agent import ros_transport as rt
from bearing_as_agent.node_lifetime import make_executor, set_parent_death_signal
from bearing_as_agent.signing import split
from bearing_as_sim.ros.recorder import BagWriter, RecordError

DRAIN_IDLE_S = 0.5
DRAIN_MAX_S = 10.0
DONE_STATUS = 1  # StepDone.DONE
STOPPED = 1 << 62  # progress value after an early stop: nobody should wait for this recorder any more


def message_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def offered_qos(info) -> dict:
    q = info.qos_profile
    return {"history": q.history.name, "depth": q.depth, "reliability": q.reliability.name,
            "durability": q.durability.name, "deadline_ns": q.deadline.nanoseconds,
            "lifespan_ns": q.lifespan.nanoseconds, "liveliness": q.liveliness.name,
            "liveliness_lease_duration_ns": q.liveliness_lease_duration.nanoseconds,
            "avoid_ros_namespace_conventions": q.avoid_ros_namespace_conventions}


def reader_qos(infos):
    """The subscription that matches every publisher (rosbag2's rule) with a deep history: the reader cache
    holds what arrived while the recorder was busy writing."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    local = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if local else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder")
        from std_msgs.msg import Int64

        from bearing_as_agent import ros_cdr

        bag_dir = str(rt.declare(self, "bag_dir", ""))
        self.topics = [t for t in str(rt.declare(self, "record_topics", "")).split(",") if t]
        self.status_file = str(rt.declare(self, "status_file", ""))
        self.n = int(rt.declare(self, "n", 0))
        min_free = float(rt.declare(self, "record_min_free_mb", 64.0))
        if not bag_dir or not self.topics:
            raise ValueError("parameters bag_dir and record_topics are required")
        try:
            self.bag = BagWriter(bag_dir, min_free)
        except RecordError as exc:
            raise ValueError(str(exc)) from exc
        self.decode_done = ros_cdr.DECODERS["StepDone"]
        # --auth: the bag stores each message's CDR body without its signature trailer (rosbag2 readers check
        # the CDR size; bearing_as_agent.signing)
        self.unsigned = split if bool(rt.declare(self, "auth", False)) else None
        self.subs = {}
        self.done_count: dict[int, int] = {}
        self.progress = None
        self.msg_progress = Int64()
        self.pub_progress = self.create_publisher(Int64, "/recorder/progress", rt.qos_visual())
        self.last_message = time.monotonic()
        self.stop_requested = False
        self.reported = False
        self.create_timer(0.05, self.on_timer)
        self.get_logger().info(f"recording {len(self.topics)} topics into {bag_dir}")

    def on_timer(self) -> None:
        """Subscribe to each recorded topic whose publishers are known; announce -1 when all are."""
        for topic in self.topics:
            if topic in self.subs:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = infos[0].topic_type
            self.bag.add(topic, msgtype, [offered_qos(i) for i in infos])
            self.subs[topic] = self.create_subscription(message_class(msgtype), topic,
                                                        lambda data, topic=topic: self.on_message(topic, data),
                                                        reader_qos(infos), raw=True)
        if self.bag.error and not self.reported:
            self.stop_early()
        if self.progress is None and len(self.subs) == len(self.topics):
            self.send_progress(-1)
        elif self.progress == -1:
            self.send_progress(-1)  # repeated until the run starts (the simulator may subscribe late)

    def send_progress(self, value: int) -> None:
        self.progress = value
        self.msg_progress.data = int(value)
        self.pub_progress.publish(self.msg_progress)

    def on_message(self, topic: str, data) -> None:
        self.last_message = time.monotonic()
        if self.unsigned is not None:
            data = self.unsigned(data)
        if not self.bag.write(topic, time.time_ns(), data):
            if self.bag.error and not self.reported:
                self.stop_early()
            return
        if self.n and topic.endswith("/step_done"):
            msg = self.decode_done(data)
            if msg.status == DONE_STATUS:
                step = int(msg.step)
                c = self.done_count[step] = self.done_count.get(step, 0) + 1
                if c == self.n:
                    del self.done_count[step]
                    self.send_progress(step)

    def stop_early(self) -> None:
        """Out of space (or a write error): close the bag now, say why, release the simulator."""
        self.reported = True
        try:
            self.bag.close()
        except RecordError as exc:
            self.bag.error = str(exc)
        print(f"error: {self.bag.error}", file=sys.stderr, flush=True)
        self.get_logger().error(self.bag.error)
        self.send_progress(STOPPED)

    def finish(self) -> None:
        error = self.bag.error
        try:
            self.bag.close()
        except RecordError as exc:
            error = str(exc)
            print(f"error: {error}", file=sys.stderr, flush=True)
        if self.status_file:
            tmp = self.status_file + ".tmp"
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump({"recorded": self.bag.counts, "error": error, "bag": self.bag.path}, fh, indent=1)
            os.replace(tmp, self.status_file)


def main(args=None) -> int:
    """Spin until SIGINT/SIGTERM, then drain (messages still in flight are stored) and close the bag."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    set_parent_death_signal()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RecorderNode()
    except ValueError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    stop = {"at": None}

    def on_signal(_signum, _frame):
        stop["at"] = stop["at"] or time.monotonic()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    executor, _ = make_executor()
    executor.add_node(node)
    try:
        while True:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if stop["at"] is not None and (now - node.last_message > DRAIN_IDLE_S or now - stop["at"] > DRAIN_MAX_S):
                break
    finally:
        node.finish()
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
