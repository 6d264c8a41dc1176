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

from bearing_as_sim.cli.bag import METRICS, metrics_series, read_bag
from bearing_as_sim.cli.common import CliError, run_cli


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
