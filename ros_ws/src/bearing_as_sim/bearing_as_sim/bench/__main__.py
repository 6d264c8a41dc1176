"""Benchmarks: `python -m bearing_as_sim.bench experiment|distributed|ros|scale|soak|cpu|fidelity|study|animate|vehicle-fit|vehicle-separation|stress|cluster`.

Each prints measured figures (ratios side by side in one run, since these machines are noisy) and ends with
one JSON line. Targets are reported, never asserted.
"""
from __future__ import annotations

import argparse
import importlib
import sys

SUITES = {
    "experiment": ("bearing_as_sim.bench.experiment", "full default experiment vs one run at a time"),
    "distributed": ("bearing_as_sim.bench.distributed", "in-process distributed run vs centralized run"),
    "ros": ("bearing_as_sim.bench.ros", "ROS 2 lockstep/realtime throughput, CPU, max N at 50 Hz"),
    "cpu": ("bearing_as_sim.bench.cpu", "CPU time of the experiment's job list, compiled vs numpy kernels"),
    "fidelity": ("bearing_as_sim.bench.fidelity", "distributed vs centralized controller, run for run"),
    "scale": ("bearing_as_sim.bench.scale", "cost against N (7..112, rigid graph): in-process, lockstep DDS, "
                                            "50 Hz realtime with agents composed K per process"),
    "study": ("bearing_as_sim.bench.study", "wall time of the mode study (python -m bearing_as_sim.study)"),
    "animate": ("bearing_as_sim.bench.animate", "render time of a 60 s run's animation to GIF and MP4"),
    "vehicle-fit": ("bearing_as_sim.bench.vehicle_fit", "fit the lag vehicle model's tau, a_max to RotorPy's Crazyflie"),
    "vehicle-separation": ("bearing_as_sim.bench.vehicle_separation", "closest pair per seed under a vehicle with "
                                                                      "dynamics (7 drones, cycle, 20 s, in process)"),
    "stress": ("bearing_as_sim.bench.stress", "short bringups stopped at random moments: every process must "
                                              "exit in time, none left behind (stacks of a stuck one)"),
    "soak": ("bearing_as_sim.bench.soak", "one long realtime run (default N = 40, 10 min): missed deadlines, "
                                          "step latency, RSS at start and end, CPU per agent, one verdict"),
    "cluster": ("bearing_as_sim.bench.cluster", "--cluster local:W against --workers W: speed, start-up, "
                                                "overhead per chunk"),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", choices=sorted(SUITES),
                        help="; ".join(f"{k}: {v[1]}" for k, v in SUITES.items()))
    parser.add_argument("args", nargs=argparse.REMAINDER, help="options of the suite (SUITE --help lists them)")
    argv = sys.argv[1:] if argv is None else list(argv)
    # Only the first word is ours: `bench SUITE --help` must reach the suite's own parser.
    args = parser.parse_args(argv[:1] if argv and not argv[0].startswith("-") else argv)
    module = importlib.import_module(SUITES[args.suite][0])
    return int(module.main(argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
