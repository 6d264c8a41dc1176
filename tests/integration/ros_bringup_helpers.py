"""Helpers of the ROS integration tests (test_ros_*.py): run the bringup as a real process tree and look at
what it leaves behind (processes, Fast DDS shared-memory files)."""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

BRINGUP = [sys.executable, "-m", "bearing_as_sim.bringup"]


def bringup_cmd(out: Path, *args, figure: bool = False) -> list:
    """The bringup command line into `out`, quiet; without run.png unless `figure` (matplotlib's start-up and
    drawing cost about 3 s of CPU per run; the tests that check the figure ask for it)."""
    return BRINGUP + ["--out", str(out), "--quiet", *([] if figure else ["--no-figure"]),
                      *[str(a) for a in args]]


def wait_for_text(proc, text: str, timeout: float) -> bool:
    """Wait until `text` appears in the process's stdout (or it exits)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in proc.stdout_text():
            return True
        if proc.poll() is not None:
            return text in proc.stdout_text()
        time.sleep(0.1)
    return False


class Observer:
    """An rclpy node of the test on `context` that keeps the newest value of topics: `watch(cls, topic, f)`
    stores f(msg) under `topic`; `until(pred, timeout, each=None)` spins (calling `each()` before every
    spin, e.g. to publish) until pred(values) holds or the deadline passes, and returns pred's last value."""

    def __init__(self, context, name: str = "test_observer"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.values: dict = {}

    def watch(self, cls, topic: str, field):
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        # best effort matches reliable and best-effort writers and never slows the writer down
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        return self.node.create_subscription(cls, topic, lambda msg: self.values.__setitem__(topic, field(msg)),
                                             qos)

    def until(self, pred, timeout: float, each=None, period: float = 0.05):
        end = time.monotonic() + timeout
        ok = pred(self.values)
        while not ok and time.monotonic() < end:
            if each is not None:
                each()
            self.executor.spin_once(timeout_sec=period)
            ok = pred(self.values)
        return ok

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()


def wait_for_sim_step(context, step: int, timeout: float) -> int:
    """Wait until the simulator's /sim/metrics reports step >= `step`; returns the last step seen (-1: none)."""
    from bearing_as_msgs.msg import Metrics

    obs = Observer(context, "test_progress")
    try:
        obs.watch(Metrics, "/sim/metrics", lambda m: int(m.step))
        obs.until(lambda v: v.get("/sim/metrics", -1) >= step, timeout)
        return obs.values.get("/sim/metrics", -1)
    finally:
        obs.close()


def read_json(path: Path, timeout: float = 10.0) -> dict:
    end = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < end:
        time.sleep(0.1)
    return json.loads(path.read_text())


def alive(pid: int) -> bool:
    """True if `pid` runs (a zombie counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_gone(pids, timeout: float) -> list:
    end = time.monotonic() + timeout
    left = [p for p in pids if alive(p)]
    while left and time.monotonic() < end:
        time.sleep(0.1)
        left = [p for p in left if alive(p)]
    return left


def shm_snapshot() -> set:
    """Fast DDS shared-memory entries in /dev/shm (segments, port queues, their locks and mutexes)."""
    shm = Path("/dev/shm")
    return {p.name for p in shm.iterdir() if "fastrtps" in p.name} if shm.exists() else set()


def domain_ports(domain: int) -> range:
    """RTPS ports of a domain (PB 7400 + DG 250 * domain + offsets < 250): Fast DDS names its shared-memory
    port queues fastrtps_port<port>, so these entries can be told apart from other tests' on other domains
    (the segment files fastrtps_<random> cannot)."""
    return range(7400 + 250 * domain, 7400 + 250 * domain + 250)


def _port_of(name: str):
    base = name.replace("sem.", "").replace("_mutex", "").replace("_el", "")
    return int(base[len("fastrtps_port"):]) if base.startswith("fastrtps_port") and base[13:].isdigit() else None


def stale_shm(before: set, domain: int) -> list:
    """Fast DDS port entries of `domain` created since `before` that no live process holds open or mapped:
    what a process of this test that did not shut down cleanly leaves behind."""
    ports = domain_ports(int(domain))
    new = {n for n in shm_snapshot() - before if _port_of(n) in ports}
    if not new:
        return []
    held = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            for fd in (d / "fd").iterdir():
                try:
                    held.add(os.path.basename(os.readlink(fd)))
                except OSError:
                    pass
            for line in (d / "maps").read_text().splitlines():
                parts = line.split(None, 5)
                if len(parts) == 6:
                    held.add(os.path.basename(parts[5].split(" (deleted)")[0]))
        except OSError:
            continue
    # a mutex "sem.X_mutex" is held if its port X is
    return sorted(n for n in new if n not in held and n.replace("sem.", "").replace("_mutex", "") not in held)
