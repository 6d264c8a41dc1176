"""The bag writer of `bringup --record` (ROS-free): a rosbag2 directory (metadata.yaml + one MCAP file, `ros2`
profile, version 9) written with the `rosbags` library from messages that arrive already serialized (CDR),
so their bytes are stored unchanged.

The message definitions stored in the bag come from a rosbags type store of ROS 2 Jazzy (the standard
types: the distribution the nodes run on, not rosbags' newest store) plus bearing_as_msgs, registered from
the installed .msg files; the type hash of each connection is the RIHS01 hash of that definition (the one
rosidl computes, so `ros2 bag info` and rclpy agree with it).

Free space: rosbags writes the MCAP summary and metadata.yaml only on close, so a bag cut off by a full disk
would be unreadable by most tools. The writer therefore stops accepting messages when the free space on the
bag's file system falls below `min_free_mb`, or at the first OSError of a write (ENOSPC), and closes the bag
cleanly: everything written so far stays readable and `error` says why the recording stopped.
"""
from __future__ import annotations

import errno
import os
import shutil
import sys
from pathlib import Path

MSG_PACKAGE = "bearing_as_msgs"
DEFAULT_MIN_FREE_MB = 64.0  # room for the pending chunk (<= 1 MiB in memory), the summary and metadata
FREE_CHECK_BYTES = 1 << 20  # re-check the free space after this many bytes written


class RecordError(Exception):
    """The bag cannot be written (a one-line reason)."""


def msg_dir(package: str = MSG_PACKAGE) -> Path:
    """share/<package>/msg of the installed interface package: the ament prefixes first (colcon overlay, apt),
    then the running interpreter's prefix (the venv install)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        d = Path(prefix) / "share" / package / "msg"
        if d.is_dir():
            return d
    raise RecordError(f"no installed .msg files of {package} (looked in share/{package}/msg under "
                      f"{', '.join(prefixes)})")


def typestore():
    """rosbags type store: ROS 2 Jazzy's standard types plus this project's messages (from their .msg)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MSG_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def rosbags_qos(profile: dict):
    """A QoS profile as plain values (history/reliability/durability/liveliness names, depth, and the four
    durations in nanoseconds) -> rosbags' Qos, as rosbag2 stores it in offered_qos_profiles."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def dur(ns) -> QosTime:
        ns = int(ns)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(history=QosHistory[profile["history"].upper()], depth=int(profile["depth"]),
               reliability=QosReliability[profile["reliability"].upper()],
               durability=QosDurability[profile["durability"].upper()],
               deadline=dur(profile.get("deadline_ns", 0)), lifespan=dur(profile.get("lifespan_ns", 0)),
               liveliness=QosLiveliness[profile.get("liveliness", "automatic").upper()],
               liveliness_lease_duration=dur(profile.get("liveliness_lease_duration_ns", 0)),
               avoid_ros_namespace_conventions=bool(profile.get("avoid_ros_namespace_conventions", False)))


def check_target(path: str) -> None:
    """A bag goes into a new or empty directory only: never over an earlier recording."""
    if os.path.exists(path) and (not os.path.isdir(path) or os.listdir(path)):
        raise RecordError(f"--record directory {path} exists and is not empty (nothing overwritten)")


class BagWriter:
    """One bag: `add(topic, msgtype, qos_profiles)` once per topic, `write(topic, t_ns, data)` per message
    (False once the recording has stopped), `close()` at the end. `counts`: messages written per topic."""

    def __init__(self, path: str, min_free_mb: float = DEFAULT_MIN_FREE_MB, store=None):
        from rosbags.rosbag2 import StoragePlugin, Writer

        check_target(path)
        if os.path.isdir(path):
            os.rmdir(path)  # empty: rosbags creates the directory itself and refuses an existing one
        self.path = path
        self.store = store if store is not None else typestore()
        self.min_free = float(min_free_mb) * 1e6
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.error = ""
        self.closed = False
        self._since_check = 0

    def add(self, topic: str, msgtype: str, qos_profiles=()) -> None:
        if topic in self.connections:
            return
        if msgtype not in self.store.fielddefs:
            raise RecordError(f"type {msgtype} of {topic} is not in the type store (Jazzy + {MSG_PACKAGE})")
        self.connections[topic] = self.writer.add_connection(
            topic, msgtype, typestore=self.store, offered_qos_profiles=[rosbags_qos(q) for q in qos_profiles])
        self.counts[topic] = 0

    def rihs01(self, msgtype: str) -> str:
        return self.store.hash_rihs01(msgtype)

    @property
    def stopped(self) -> bool:
        return bool(self.error) or self.closed

    def free_bytes(self) -> int:
        return shutil.disk_usage(self.path).free

    def write(self, topic: str, t_ns: int, data) -> bool:
        """Store one serialized message; False (and nothing stored) once the recording has stopped."""
        if self.stopped:
            return False
        try:
            if self._since_check >= FREE_CHECK_BYTES or not self.counts[topic]:
                self._since_check = 0
                free = self.free_bytes()
                if free < self.min_free:
                    self.error = (f"recording stopped: {free / 1e6:.0f} MB free on the bag's disk, below "
                                  f"--record-min-free-mb {self.min_free / 1e6:g}")
                    return False
            self.writer.write(self.connections[topic], int(t_ns), data)
        except OSError as exc:
            why = "disk full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
            self.error = f"recording stopped: {why} while writing {self.path}"
            return False
        self.counts[topic] += 1
        self._since_check += len(data)
        return True

    def close(self) -> None:
        """Summary and metadata.yaml: the bag is complete (also after a stop for lack of space)."""
        if self.closed:
            return
        self.closed = True
        try:
            self.writer.close()
        except OSError as exc:
            self.writer.abort()
            self.error = self.error or f"recording stopped: {exc.strerror or exc} while closing {self.path}"
            raise RecordError(f"{self.error}; the bag in {self.path} has no summary (truncated)") from exc


def parse_topics(text: str) -> list[str]:
    """`--record-topics T1,T2,...` -> absolute topic names (a leading / is added)."""
    out = []
    for t in (s.strip() for s in text.split(",")):
        if not t:
            continue
        if any(c.isspace() for c in t):
            raise RecordError(f"--record-topics: {t!r} is not a topic name")
        out.append(t if t.startswith("/") else "/" + t)
    if not out:
        raise RecordError("--record-topics needs at least one topic")
    return out


def run_topics(n: int) -> list[str]:
    """Every topic a bringup of n drones publishes (what `--record` records by default)."""
    leaves = ("bearings", "proximity", "odom", "state", "step_done", "cmd_vel", "estimate")
    return ([f"/drone_{i}/{leaf}" for i in range(n) for leaf in leaves]
            + ["/clock", "/sim/metrics", "/sim/ground_truth", "/sim/estimates", "/sim/markers"])
