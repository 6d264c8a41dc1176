"""A rogue participant of test_ros_rogue.py, run as a separate process on the domain of a bringup.

  --attacks forged-step   from the start: the forged NeighborState of "drone 1" (step 2^62, p_hat = (9000,
                          9000, 9000), the rest a real drone 1's initial message), unsigned, every 50 ms
  --attacks forged,wrong-key,replay,future   once the file --go exists (the test creates it when the run is
                          running: endpoints made earlier would count as matches of the run's own
                          discovery), on every drone topic of the run (bearings, proximity, odom, state,
                          step_done, cmd_vel of every drone), in turns:
      forged     the newest real message of the topic, with altered contents, unsigned
      wrong-key  the same, signed with this process's own key as the topic's owner (a bad signature), and as
                 the next participant (a key that is not the topic's)
      replay     real messages captured on the topic, sent again unchanged (the newest and one a few older)
      future     the altered message with its step 50 steps ahead and 2^62, signed with this process's key
                 (so that only the step can give it away)

Every message sent is counted by attack in the JSON file --report (rewritten every 0.2 s and at exit).
SIGINT / SIGTERM: clean rclpy shutdown, exit 0.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from collections import deque
from pathlib import Path

import rclpy
from bearing_as_msgs.msg import Bearings, NeighborState, Proximity, StepDone
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from bearing_as_agent import ros_transport as rt
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.core.scenario import initial_conditions
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.signing import Signer, split

FORGED_STEP = 2 ** 62
LEAVES = {"bearings": Bearings, "proximity": Proximity, "odom": Odometry, "state": NeighborState,
          "step_done": StepDone, "cmd_vel": TwistStamped}
SIM_INDEX = 0   # keystore.identities: sim, drone_0, ..., drone_{n-1}


def owner_index(leaf: str, i: int) -> int:
    return SIM_INDEX if leaf in ("bearings", "proximity", "odom") else 1 + i


def forged_step_message(n: int, graph: str, seed: int) -> bytes:
    """The issue's forged message: drone 1's real initial message with step 2^62 and p_hat 9 km away."""
    params = Params(n=n, seed=seed)
    g = make_graph(graph, n)
    _, p_hat0 = initial_conditions(seed, params)
    msg = make_agent(g, 1, params, p_hat0[1], method="as", dist=DistParams(), seed=seed).initial_message()
    msg.step, msg.p_hat = FORGED_STEP, (9000.0, 9000.0, 9000.0)
    return serialize_message(rt.state_msg(msg, 0.0))


def altered(leaf: str, body: bytes, dt: float, step_shift: int | None = None) -> bytes:
    """A real message of `leaf` with valid-looking but wrong contents (and its step moved, if asked)."""
    m = deserialize_message(split(body), LEAVES[leaf])
    if leaf == "state":
        m.p_hat[:] = [9000.0, 9000.0, 9000.0]
    elif leaf == "bearings":
        m.bearings = [-b for b in m.bearings]
    elif leaf == "proximity":
        m.rel_positions = [0.5 * v for v in m.rel_positions]
    elif leaf == "odom":
        m.twist.twist.linear.x += 5.0
    elif leaf == "step_done":
        m.velocity[:] = [5.0, 5.0, 5.0]
    else:
        m.twist.linear.x = 5.0
    if step_shift is not None:
        if hasattr(m, "step"):
            m.step = FORGED_STEP if step_shift < 0 else int(m.step) + step_shift
        else:   # a stamp's seconds are an int32: the farthest future a stamp can say
            step = int(2.0e9 / dt) if step_shift < 0 else rt.stamp_step(m.header, dt) + step_shift
            rt.set_stamp(m.header.stamp, step * dt)
    return serialize_message(m)


def step_of(leaf: str, m, dt: float) -> int:
    return int(m.step) if hasattr(m, "step") else rt.stamp_step(m.header, dt)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--graph", default="cycle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dt", type=float, required=True)
    ap.add_argument("--attacks", required=True)
    ap.add_argument("--go", default="")
    ap.add_argument("--report", required=True)
    ap.add_argument("--period", type=float, default=0.05)
    args = ap.parse_args()
    attacks = [a for a in args.attacks.split(",") if a]
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))

    import nacl.signing

    rclpy.init()
    node = rclpy.create_node("rogue")
    sent = {a: 0 for a in attacks}
    report = Path(args.report)

    def write_report():
        tmp = report.with_suffix(".tmp")
        tmp.write_text(json.dumps({"sent": sent, "go": started}))
        tmp.replace(report)

    # reliable keep-last: matches the run's reliable (lockstep) and best-effort (realtime) readers
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=50,
                     durability=DurabilityPolicy.VOLATILE)
    capture_qos = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=50)
    pubs, captured = {}, {}
    mine: dict[bytes, None] = {}   # what this node sent lately (oldest first)
    started = False
    forged_step = None
    if "forged-step" in attacks:
        forged_step = forged_step_message(args.n, args.graph, args.seed)
        pubs["/drone_1/state"] = node.create_publisher(NeighborState, "/drone_1/state", qos)
    own_key = nacl.signing.SigningKey.generate()
    topics = [(rt.topic(i, leaf), leaf, i) for i in range(args.n) for leaf in LEAVES]
    turn = 0
    last_report = 0.0
    try:
        next_turn = time.monotonic()
        while not stop:
            rclpy.spin_once(node, timeout_sec=max(0.0, next_turn - time.monotonic()))
            if time.monotonic() < next_turn:
                continue
            # a steady rate, one turn of attacks every period, and no catching up after a stall of this
            # process (a burst of turns would be a flood: the threat model leaves flooding out)
            next_turn = max(next_turn + args.period, time.monotonic())
            if forged_step is not None:
                pubs["/drone_1/state"].publish(forged_step)
                sent["forged-step"] += 1
            if not started and args.go and Path(args.go).exists():
                started = True
                for name, leaf, _ in topics:
                    captured[name] = deque(maxlen=8)
                    # a reader gets this node's own messages too: only the run's are captured
                    node.create_subscription(LEAVES[leaf], name,
                                             lambda b, name=name: b in mine or captured[name].append(b),
                                             capture_qos, raw=True)
                    pubs.setdefault(name, node.create_publisher(LEAVES[leaf], name, qos))
            kinds = [a for a in attacks if a != "forged-step"]
            if started and kinds:
                kind = kinds[turn % len(kinds)]
                turn += 1
                for name, leaf, i in topics:
                    got = captured[name]
                    if not got:
                        continue
                    owner = owner_index(leaf, i)
                    if kind == "forged":
                        out = [altered(leaf, got[-1], args.dt)]
                    elif kind == "wrong-key":
                        body = altered(leaf, got[-1], args.dt)
                        out = [Signer(own_key, owner).sign(name, body, 0),
                               Signer(own_key, (owner + 1) % (args.n + 1)).sign(name, body, 0)]
                    elif kind == "replay":
                        out = [got[-1]] + ([got[0]] if len(got) > 1 else [])
                    else:
                        out = []
                        for shift in (50, -1):
                            body = altered(leaf, got[-1], args.dt, shift)
                            m = deserialize_message(body, LEAVES[leaf])
                            out.append(Signer(own_key, owner).sign(name, body, step_of(leaf, m, args.dt)))
                    for buf in out:
                        pubs[name].publish(buf)
                        mine[buf] = None
                        if len(mine) > 4096:
                            del mine[next(iter(mine))]
                    sent[kind] += len(out)
            if time.monotonic() - last_report > 0.2:
                last_report = time.monotonic()
                write_report()
    finally:
        write_report()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
