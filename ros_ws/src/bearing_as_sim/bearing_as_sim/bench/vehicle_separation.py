"""Closest pair under a vehicle with dynamics: `python -m bearing_as_sim.bench vehicle-separation
[--vehicle rotorpy] [--seeds 0-6] [--workers 2]`.

The measurement of docs/method.md, "Collision avoidance for the lag" ("Under rotorpy"): the in-process
distributed backend (World and Agents, engines/distributed.py), 7 drones on the cycle, AS, the paper's
parameters, 20 s, one run per seed. Prints each seed's closest pair (min_distance over the states t = 0..T),
the states with a pair closer than d_safe, the flown peaks and the formation error at T, the target (every
pair at or above d_safe - 0.02 m) and its outcome; ends with one JSON line. A target is reported, not asserted.
About 60 s of CPU per seed under rotorpy.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bearing_as_sim.cli import common as cli_common

MISMATCH = 0.02      # what the filter's model may miss of the vehicle [m] (tests/integration/test_ros_vehicle.py)
KEYS = ("min_distance", "below_ds_steps", "formation_error_final", "flown_speed_peak", "accel_peak")


def parse_seeds(text: str) -> list[int]:
    """'0-6' or '0,2,5' -> seeds."""
    try:
        seeds = []
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        raise cli_common.CliError(f"--seeds must be like 0-6 or 0,2,5, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise cli_common.CliError(f"--seeds must be like 0-6 or 0,2,5, got {text!r}")
    return seeds


def build_parser():
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench vehicle-separation", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicle", default="rotorpy", choices=("integrator", "lag", "rotorpy"),
                   help="vehicle model (default rotorpy)")
    p.add_argument("--seeds", default="0-6", help="seeds, e.g. 0-6 or 0,2,5 (default 0-6)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds (default 20)")
    p.add_argument("--workers", type=int, default=2, help="processes, one run each (default 2)")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.distributed import simulate

    a = build_parser().parse_args(argv)
    seeds = parse_seeds(a.seeds)
    if a.workers < 1:
        raise cli_common.CliError(f"--workers must be >= 1, got {a.workers}")
    params = Params(n=7, duration=a.duration, vehicle=a.vehicle)
    t0 = time.perf_counter()
    res = simulate(make_graph("cycle", params.n), params, seeds, "as", workers=a.workers)
    rows = [{"seed": s, **{k: float(res[k][r]) for k in KEYS}} for r, s in enumerate(seeds)]
    for row in rows:
        row["below_ds_steps"] = int(row["below_ds_steps"])
        print(f"seed {row['seed']}: closest pair {row['min_distance']:.4f} m, {row['below_ds_steps']} states below "
              f"d_safe, formation error at T {row['formation_error_final']:.3f} m, flown peaks "
              f"{row['flown_speed_peak']:.2f} m/s, {row['accel_peak']:.2f} m/s^2", flush=True)
    floor = params.d_safe - MISMATCH
    worst = min(r["min_distance"] for r in rows)
    held = sum(r["min_distance"] >= floor for r in rows)
    print(f"{a.vehicle}, {len(seeds)} seeds in {time.perf_counter() - t0:.0f} s: worst {worst:.4f} m; target "
          f">= {floor:.2f} m held in {held} of {len(rows)}")
    print(json.dumps({"vehicle": a.vehicle, "duration": a.duration, "target": floor, "worst": worst,
                      "held": held, "runs": rows}))
    return 0
