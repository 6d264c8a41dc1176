"""One side of the DDS ping-pong of test_dds_pingpong.py (run as a separate process).

  ping --token T: publishes a bearing_as_msgs/Bearings with known content (step = T) on /pingpong/bearings
                  every 0.1 s until it receives the matching StepDone on /pingpong/step_done; exit 0.
  pong --token T: waits for that Bearings, checks every field, answers each ping with StepDone(id, step,
                  velocity = 2 * weights + sum of the bearings); exit 0 once the ping side has
                  matched its reply writer and left again (or stopped pinging for 5 s).
Both exit 1 with a one-line reason after --timeout seconds without the expected message (e.g. across
different ROS_DOMAIN_IDs) or on wrong content; SIGINT exits 130 after a clean rclpy shutdown.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy

from bearing_as_msgs.msg import Bearings, StepDone

DRONE = 3
NEIGHBORS = [1, 4]
BEARINGS = [0.6, 0.8, 0.0, 0.0, -0.6, 0.8]  # two unit vectors
WEIGHTS = [0.1, -0.2, 0.3]  # any float64[] field: here `weights`, three values
PING_SILENCE_S = 5.0  # pings stopped this long after answering = the ping side is gone (it pings every 0.1 s)


def expected_velocity(bearings, applied):
    return [2.0 * applied[a] + sum(bearings[3 * k + a] for k in range(len(bearings) // 3)) for a in range(3)]


def content_problem(msg: Bearings, token: int) -> str | None:
    """Why `msg` is not the ping of this token, or None."""
    if msg.step != token:
        return f"step {msg.step} != token {token}"
    if msg.id != DRONE or list(msg.neighbor_ids) != NEIGHBORS or msg.header.frame_id != "world":
        return f"id/neighbor_ids/frame wrong: {msg.id} {list(msg.neighbor_ids)} {msg.header.frame_id!r}"
    if len(msg.bearings) != 6 or any(abs(a - b) > 0 for a, b in zip(msg.bearings, BEARINGS)):
        return f"bearings wrong: {list(msg.bearings)}"
    if any(abs(a - b) > 0 for a, b in zip(msg.weights, WEIGHTS)):
        return f"weights wrong: {list(msg.weights)}"
    return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("role", choices=["ping", "pong"])
    parser.add_argument("--token", type=int, required=True)
    parser.add_argument("--timeout", type=float, default=30.0)
    args = parser.parse_args(argv)

    rclpy.init()
    node = rclpy.create_node(f"pingpong_{args.role}")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    state = {"done": False, "error": None, "answers": 0}

    if args.role == "ping":
        pub = node.create_publisher(Bearings, "/pingpong/bearings", qos)

        def on_done(msg: StepDone):
            if msg.step != args.token:
                return  # another test's traffic would be a fixture bug, but is not this reply
            want = expected_velocity(BEARINGS, WEIGHTS)
            if msg.id != DRONE or any(not math.isclose(a, b, abs_tol=1e-12) for a, b in zip(msg.velocity, want)):
                state["error"] = f"wrong StepDone: id={msg.id} velocity={list(msg.velocity)} want {want}"
            state["done"] = True

        node.create_subscription(StepDone, "/pingpong/step_done", on_done, qos)

        def send():
            msg = Bearings()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = "world"
            msg.id, msg.step, msg.neighbor_ids = DRONE, args.token, NEIGHBORS
            msg.bearings, msg.weights = BEARINGS, WEIGHTS
            pub.publish(msg)

        node.create_timer(0.1, send)
    else:
        pub = node.create_publisher(StepDone, "/pingpong/step_done", qos)

        def on_bearings(msg: Bearings):
            problem = content_problem(msg, args.token)
            if problem:
                state["error"] = problem
                state["done"] = True
                return
            reply = StepDone()
            reply.header = msg.header
            reply.id, reply.step = msg.id, msg.step
            reply.velocity = expected_velocity(list(msg.bearings), list(msg.weights))
            pub.publish(reply)
            if state["answers"] == 0:
                print(f"pong: received Bearings id={msg.id} step={msg.step}", flush=True)
            state["answers"] += 1
            state["last_ping"] = time.monotonic()
            state["matched"] = state.get("matched", False) or pub.get_subscription_count() > 0

        node.create_subscription(Bearings, "/pingpong/bearings", on_bearings, qos)

        # Keep answering every ping until the ping side leaves (it leaves once it got a reply): exiting
        # after the first answer could drop the reply before delivery. Leaving shows as our reply writer's
        # subscription count dropping back to 0 after a match, or -- if that match/unmatch was too short to
        # be seen, or the endpoint-removal announcement is lost and Fast DDS waits for the 20 s participant
        # lease -- as the pings stopping (the ping side pings every 0.1 s until it has its reply).
        def watch_peer():
            count = pub.get_subscription_count()
            state["matched"] = state.get("matched", False) or count > 0
            silent = time.monotonic() - state.get("last_ping", time.monotonic())
            if state["answers"] and ((state["matched"] and count == 0) or silent > PING_SILENCE_S):
                state["done"] = True

        node.create_timer(0.05, watch_peer)

    rc = 1
    deadline = time.monotonic() + args.timeout
    try:
        while not state["done"] and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if state["error"]:
            print(f"{args.role}: {state['error']}", file=sys.stderr)
        elif state["done"]:
            print(f"{args.role}: ok", flush=True)
            rc = 0
        else:
            print(f"{args.role}: no message within {args.timeout:g} s", file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        rc = 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    sys.exit(main())
