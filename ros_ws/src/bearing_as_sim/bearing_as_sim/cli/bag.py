"""Reading a bag of `bringup --record` (rosbags' AnyReader, with the message definitions stored in the bag:
no ROS needed): messages by topic, the /sim/metrics series, and how far a truncated bag can be read."""
from __future__ import annotations

import os

import numpy as np

from bearing_as_sim.cli.common import CliError

METRICS = "/sim/metrics"
METRIC_FIELDS = ("lambda4", "lambda5", "estimation_error", "formation_error", "peak_speed")


def stamp_s(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def readable_until(bag: str) -> str:
    """For a bag rosbags cannot open: how far its MCAP file can be read record by record (the file is
    written in 1 MiB chunks; a cut-off one ends the readable part)."""
    try:
        from mcap.stream_reader import StreamReader
        from mcap.records import Channel, Message
    except ImportError:  # pragma: no cover - mcap is a pinned requirement
        return ""
    files = sorted(f for f in os.listdir(bag) if f.endswith(".mcap")) if os.path.isdir(bag) else []
    if not files:
        return ""
    first = last = None
    count = 0
    clock_channels = set()
    sim_t = None
    try:
        with open(os.path.join(bag, files[0]), "rb") as fh:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, Channel) and rec.topic == "/clock":
                    clock_channels.add(rec.id)
                elif isinstance(rec, Message):
                    first = rec.log_time if first is None else first
                    last = rec.log_time
                    count += 1
                    if rec.channel_id in clock_channels and len(rec.data) >= 12:
                        # rosgraph_msgs/Clock in CDR: 4-byte encapsulation header, int32 sec, uint32 nanosec
                        sec = int.from_bytes(rec.data[4:8], "little", signed=True)
                        sim_t = sec + 1e-9 * int.from_bytes(rec.data[8:12], "little")
    except Exception:  # noqa: BLE001 - the truncation point is what we are looking for
        pass
    if first is None:
        return "no message can be read"
    where = f"{(last - first) * 1e-9:.2f} s of recording ({count} messages)"
    return f"readable up to {where}" + (f", simulated time {sim_t:.2f} s" if sim_t is not None else "")


def read_bag(bag: str, topics) -> dict:
    """{topic: [(log time [ns], message), ...]} for the given topics, in log-time order. CliError (one line)
    when the bag is missing, not a rosbag2 bag, unreadable or truncated."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    if not os.path.exists(bag):
        raise CliError(f"no bag at {bag}")
    if not os.path.isdir(bag):
        raise CliError(f"{bag} is not a rosbag2 bag directory (metadata.yaml + .mcap)")
    out: dict = {t: [] for t in topics}
    try:
        with AnyReader([Path(bag)]) as reader:
            conns = [c for c in reader.connections if c.topic in out]
            for conn, t_ns, raw in reader.messages(connections=conns):
                out[conn.topic].append((t_ns, reader.deserialize(raw, conn.msgtype)))
    except Exception as exc:  # noqa: BLE001 - any reader failure is bad input: one line
        why = " ".join(str(exc).split()) or type(exc).__name__
        extent = readable_until(bag)
        raise CliError(f"cannot read the bag {bag} ({why})" + (f"; truncated: {extent}" if extent else "")) from None
    return out


def metrics_series(messages) -> dict:
    """/sim/metrics messages -> series (t, step and each metric; one entry per recorded step, by step)."""
    by_step = {}
    for _, m in messages:
        by_step[int(m.step)] = m  # a step appears once; keyed to be safe against a duplicate
    steps = sorted(by_step)
    rows = [by_step[k] for k in steps]
    series = {"t": np.array([stamp_s(m.header.stamp) for m in rows]), "step": np.array(steps, dtype=np.int64)}
    for f in METRIC_FIELDS + ("rejected_messages", "missed_steps"):
        series[f] = np.array([float(getattr(m, f)) for m in rows])
    return series
