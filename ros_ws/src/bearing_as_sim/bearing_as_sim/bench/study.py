"""Benchmark of the study: `python -m bearing_as_sim.bench study [--runs R] [--duration T]`.

Runs `python -m bearing_as_sim.study` with --runs R and --duration T (default 5 runs x 20 s, both steps,
every task and profile, the three default graphs) in a temporary folder, times it, and extrapolates to the
default study (50 runs x 200 s) by the ratio of run-steps. The extrapolation is linear in runs x steps: the
batch's fixed costs (numba start-up, worker fork) and the per-call overhead of small batches (a batch of 5
runs costs far more per run than one of 50) make it an overestimate for small R and T. `--full` runs the default study itself instead (about half an hour on 2 cores).
`--sensing` times the sensing study instead: `--fovs 360,120,90 --sensing-ranges 0,5 --graphs
cycle,rbr,complete --runs 20` (its sweep defaults: oriented and yaw-free, paper profile), by default on a
4 s horizon with its 20 runs, extrapolated to T = 200 s by the ratio of steps.
Ends with one JSON line {"study", "measured_s", "runs", "duration", "default_study_s", "extrapolated",
"target_s"}. Target: either study in at most 30 minutes on 2 cores; reported, never asserted.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError

DEFAULT_RUNS, DEFAULT_DURATION, TARGET_S = 50, 200.0, 1800.0
SENSING_RUNS = 20
SENSING_ARGS = ["--fovs", "360,120,90", "--sensing-ranges", "0,5", "--graphs", "cycle,rbr,complete"]


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench study", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=None,
                   help="runs per cell of the timed study (default 5; with --sensing 20)")
    p.add_argument("--duration", type=float, default=None,
                   help="horizon of the timed study [s] (default 20; with --sensing 4)")
    p.add_argument("--sensing", action="store_true", help="time the sensing study (limited cameras) instead")
    p.add_argument("--full", action="store_true", help="time the default study itself (no extrapolation)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the study's)")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _main(argv) -> int:
    args = build_parser().parse_args(argv)
    full_runs = SENSING_RUNS if args.sensing else DEFAULT_RUNS
    if args.full:
        runs, duration = full_runs, DEFAULT_DURATION
    else:
        runs = args.runs if args.runs is not None else (SENSING_RUNS if args.sensing else 5)
        duration = args.duration if args.duration is not None else (4.0 if args.sensing else 20.0)
    if runs < 1 or not duration > 0:
        raise CliError(f"--runs must be at least 1 and --duration positive, got {runs}, {duration}")
    with tempfile.TemporaryDirectory(prefix="bench_study_") as out:
        cmd = [sys.executable, "-m", "bearing_as_sim.study", "--runs", str(runs), "--duration", f"{duration:g}",
               "--out", out, "--no-figures", "--no-progress"] + (SENSING_ARGS if args.sensing else []) + \
            ([] if args.workers is None else ["--workers", str(args.workers)])
        print("bench study: " + " ".join(cmd[1:]), flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=sys.stderr)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise CliError(f"the study exited with code {proc.returncode}")
    scale = (full_runs * DEFAULT_DURATION) / (runs * duration)
    default_s = wall * scale
    name = "sensing" if args.sensing else "default"
    print(f"bench study: {runs} runs x {duration:g} s took {wall:.1f} s; {name} study ({full_runs} x 200 s) "
          f"{'measured' if args.full else 'extrapolated'}: {default_s:.0f} s (target <= {TARGET_S:.0f} s)")
    print(json.dumps({"study": name, "measured_s": round(wall, 2), "runs": runs, "duration": duration,
                      "default_study_s": round(default_s, 1), "extrapolated": not args.full,
                      "target_s": TARGET_S}))
    return 0
