"""Look inside a running system without ros2cli (not on PyPI): `python -m bearing_as_sim.inspect`

  list [-t]                  topics (and types), like `ros2 topic list [-t]`
  echo TOPIC [-n COUNT]      print messages as YAML-like text, like `ros2 topic echo`
  hz TOPIC [--window N]      publishing rate, like `ros2 topic hz`
  nodes                      every node with the topics it subscribes to and publishes (the ROS graph)

Honours --domain-id (else $ROS_DOMAIN_ID); discovery is localhost-only unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise. Exit code 2 on a bad command line or an unknown topic.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time

from bearing_as_agent import ros_transport as rt
from bearing_as_agent.node_lifetime import make_executor


def _parser():
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.inspect", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain-id", dest="domain_id", type=int, default=None)
    p.add_argument("--wait", type=float, default=2.0, help="discovery wait before answering [s]")
    # the same two options are accepted after the sub-command too (SUPPRESS: no default to override with)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--domain-id", dest="domain_id", type=int, default=argparse.SUPPRESS)
    common.add_argument("--wait", type=float, default=argparse.SUPPRESS)
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("list", parents=[common])
    s.add_argument("-t", "--show-types", action="store_true")
    s = sub.add_parser("echo", parents=[common])
    s.add_argument("topic")
    s.add_argument("-n", "--count", type=int, default=0, help="stop after COUNT messages (0 = never)")
    s.add_argument("--json", action="store_true", help="one JSON object per line instead of YAML-like text")
    s.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0 = never)")
    s = sub.add_parser("hz", parents=[common])
    s.add_argument("topic")
    s.add_argument("--window", type=int, default=1000)
    s.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0 = never)")
    s = sub.add_parser("nodes", parents=[common])
    s.add_argument("--json", action="store_true")
    return p


def message_class(type_name: str):
    """'pkg/msg/Type' -> the Python class."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def to_yaml(value, indent: int = 0) -> str:
    pad = "  " * indent
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            if isinstance(v, dict) and v:
                lines.append(f"{pad}{k}:\n{to_yaml(v, indent + 1)}")
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                lines.append(f"{pad}{k}:")
                for item in v:
                    body = to_yaml(item, indent + 2).lstrip()
                    lines.append(f"{pad}- {body}")
            else:
                lines.append(f"{pad}{k}: {json.dumps(v)}")
        return "\n".join(lines)
    return f"{pad}{json.dumps(value)}"


def graph_of(node) -> dict:
    """{'/ns/name': {'subscriptions': [...], 'publishers': [...]}} of every node discovered."""
    out = {}
    for name, ns in node.get_node_names_and_namespaces():
        full = (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name
        try:
            subs = node.get_subscriber_names_and_types_by_node(name, ns)
            pubs = node.get_publisher_names_and_types_by_node(name, ns)
        except Exception:  # noqa: BLE001 - the node vanished between the two calls
            continue
        out[full] = {"subscriptions": sorted(t for t, _ in subs), "publishers": sorted(t for t, _ in pubs)}
    return out


def _discover(node, executor, wait: float, settle: float = 1.5, longest: float = 15.0) -> None:
    """Spin at least `wait` s, then until the set of topics has not grown for `settle` s (discovery of
    many processes on a loaded machine takes several seconds), at most `longest` s."""
    start = time.monotonic()
    seen, changed = set(), start
    while True:
        executor.spin_once(timeout_sec=0.1)
        now = time.monotonic()
        names = {n for n, _ in node.get_topic_names_and_types()}
        if names != seen:
            seen, changed = names, now
        if now - start >= wait and now - changed >= settle or now - start >= longest:
            return


def _find_type(node, executor, topic: str, wait: float) -> str | None:
    end = time.monotonic() + wait
    while True:
        for name, types in node.get_topic_names_and_types():
            if name == topic and types:
                return types[0]
        if time.monotonic() > end:
            return None
        executor.spin_once(timeout_sec=0.1)


def run(args) -> int:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=None)
    node = rclpy.create_node(f"inspect_{os.getpid()}", start_parameter_services=False)
    executor, _ = make_executor()
    executor.add_node(node)
    me = node.get_fully_qualified_name()
    try:
        if args.cmd == "list":
            _discover(node, executor, args.wait)
            for name, types in sorted(node.get_topic_names_and_types()):
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
            return 0
        if args.cmd == "nodes":
            _discover(node, executor, args.wait)
            g = {k: v for k, v in graph_of(node).items() if k != me}
            if args.json:
                print(json.dumps(g, sort_keys=True))
            else:
                for k in sorted(g):
                    print(k)
                    print("  subscribes: " + " ".join(g[k]["subscriptions"]))
                    print("  publishes:  " + " ".join(g[k]["publishers"]))
            return 0
        type_name = _find_type(node, executor, args.topic, max(args.wait, 5.0))
        if type_name is None:
            print(f"error: topic {args.topic!r} not found (domain {os.environ.get('ROS_DOMAIN_ID', '0')})",
                  file=sys.stderr)
            return 2
        cls = message_class(type_name)
        # Best effort matches both reliable and best-effort publishers.
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        if args.cmd == "echo":
            state = {"count": 0}

            def on_msg(msg):
                d = rt.msg_to_dict(msg)
                print(json.dumps(d) if args.json else to_yaml(d) + "\n---", flush=True)
                state["count"] += 1

            node.create_subscription(cls, args.topic, on_msg, qos)
            end = time.monotonic() + args.timeout if args.timeout > 0 else float("inf")
            while (args.count == 0 or state["count"] < args.count) and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.1)
            return 0
        # hz
        stamps: list[float] = []
        node.create_subscription(cls, args.topic, lambda _m: stamps.append(time.monotonic()), qos)
        start = time.monotonic()
        last_print = start
        while args.duration <= 0 or time.monotonic() - start < args.duration:
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() - last_print >= 1.0 and len(stamps) >= 2:
                last_print = time.monotonic()
                w = stamps[-args.window:]
                gaps = [b - a for a, b in zip(w, w[1:])]
                mean = sum(gaps) / len(gaps)
                std = (sum((g - mean) ** 2 for g in gaps) / len(gaps)) ** 0.5
                print(f"average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.4f}s max: {max(gaps):.4f}s "
                      f"std dev: {std:.5f}s window: {len(w)}", flush=True)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return run(args)
