"""Rebuild a run's metrics and figure from its bag alone: `python -m bearing_as_sim.replay BAG --out DIR`.

Reads the rosbag2 bag of `bringup --record` (rosbags' AnyReader, with the message definitions stored in the
bag: no ROS needed) and writes into --out: summary.json (the final metrics, as the live run's summary.json
has them), series.npz (every recorded step of /sim/metrics) and run.png. The numbers come from /sim/metrics
only: the simulator publishes it at every recorded step and at the last one, reliably, with the exact
metrics it records itself, so a lockstep run's replay equals the live summary. Ground truth and estimates
(/sim/ground_truth, /sim/estimates) are published at a wall-clock rate: they serve pictures (animate), never
numbers.

Exit codes: 0 done; 2 bad input (not a bag, unreadable or truncated: the line says up to which time it can
be read, no /sim/metrics).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from bearing_as_sim.cli.common import CliError, run_cli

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


def summary_from_series(series: dict, bag: str) -> dict:
    last = {k: v[-1] for k, v in series.items()}
    return {"source": os.path.abspath(bag), "steps": int(last["step"]), "sim_time_s": float(last["t"]),
            "recorded_steps": int(series["step"].size),
            "lambda4_final": float(last["lambda4"]), "lambda5_final": float(last["lambda5"]),
            "estimation_error_final": float(last["estimation_error"]),
            "formation_error_final": float(last["formation_error"]), "peak_speed": float(last["peak_speed"]),
            "rejected_messages": int(last["rejected_messages"]), "missed_steps": int(last["missed_steps"])}


def replay(bag: str, out: str) -> dict:
    from bearing_as_sim.cli.figures import run_figure

    series = metrics_series(read_bag(bag, [METRICS])[METRICS])
    if not series["step"].size:
        raise CliError(f"the bag {bag} has no {METRICS} messages (record it: --record-topics must include it)")
    os.makedirs(out, exist_ok=True)
    summary = summary_from_series(series, bag)
    np.savez(os.path.join(out, "series.npz"), **series)
    if series["t"].size > 1:
        run_figure({k: series[k] for k in ("t", "lambda4", "lambda5", "estimation_error", "formation_error")},
                   os.path.join(out, "run.png"), title=f"replay of {os.path.basename(os.path.abspath(bag))}")
    tmp = os.path.join(out, "summary.json.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1)
    os.replace(tmp, os.path.join(out, "summary.json"))
    return summary


def build_parser():
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.replay", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", metavar="BAG", help="bag directory written by bringup --record")
    p.add_argument("--out", required=True, help="output folder (summary.json, series.npz, run.png)")
    return p


def main(argv=None) -> int:
    def _main(av):
        args = build_parser().parse_args(av)
        s = replay(args.bag, args.out)
        print(f"replay: {os.path.join(args.out, 'summary.json')} ({s['steps']} steps, lambda4 {s['lambda4_final']},"
              f" estimation error {s['estimation_error_final']}, formation error {s['formation_error_final']})")
        return 0

    return run_cli(_main, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
