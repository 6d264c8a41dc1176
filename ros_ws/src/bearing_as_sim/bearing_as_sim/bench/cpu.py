"""CPU-time benchmark of the centralized simulator on the full experiment's job list (core owner):
`python -m bearing_as_sim.bench cpu [--duration 20] [--runs 50] [--workers 2] [--record-every 10]
[--forms compiled,numpy] [--vehicles integrator,lag]`.

Runs graphs line, cycle, rbr x --runs seeds x methods as, clf through `simulate_many(..., workers=)` on a
reduced horizon and prints the CPU time summed over the main process and the (waited-for) workers, and
its linear extrapolation to T = 200 s. CPU time, not wall time, because the machine is shared: at load
the wall time measures the other processes. `wall on 2 idle cores` = extrapolated CPU / 2 (the two
workers get equal shares of AS and CLF runs). With --forms compiled,numpy (the default when numba is
installed) the same work runs with the numba kernels and with the numpy forms, back to back, and the ratio
is printed: paired, so that the machine's load affects both alike. With --vehicles integrator,lag each form
runs once per vehicle model, alternating, and the lag's CPU over the integrator's is printed (the lag's cost
per step in the batched engine). Reported, never asserted.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench cpu", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=20.0, help="simulated horizon [s] (default 20)")
    p.add_argument("--runs", type=int, default=50, help="runs per graph and method (default 50)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--record-every", dest="record_every", type=int, default=10,
                   help="steps between records (default 10 = the experiment's 0.1 s)")
    p.add_argument("--forms", default=None,
                   help="comma-separated: compiled (numba kernels), numpy (default: both if numba is installed)")
    p.add_argument("--vehicles", default="integrator",
                   help="comma-separated vehicle models to time (integrator, lag; default integrator)")
    try:
        args = p.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if not (args.duration > 0) or args.runs < 1 or args.workers < 1 or args.record_every < 1:
        print("error: --duration must be > 0 and --runs, --workers, --record-every >= 1", file=sys.stderr)
        return 2
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.centralized import simulate_many

    params = Params(duration=args.duration)
    seeds = list(range(args.runs))
    jobs = [(make_graph(g, params.n), m, seeds) for g in ("line", "cycle", "rbr") for m in ("as", "clf")]
    from bearing_as_sim.engines.kernels import jit as _numba
    forms = (args.forms.split(",") if args.forms else (["compiled", "numpy"] if _numba.available() else ["numpy"]))
    forms = [f.strip() for f in forms if f.strip()]
    bad = [f for f in forms if f not in ("compiled", "numpy")]
    if bad or not forms:
        print(f"error: --forms takes compiled and/or numpy, got {args.forms!r}", file=sys.stderr)
        return 2
    if "compiled" in forms and not _numba.available():
        print("error: --forms compiled needs numba (not installed, or BEARING_AS_NUMBA=0)", file=sys.stderr)
        return 2
    vehicles = [v.strip() for v in args.vehicles.split(",") if v.strip()]
    if not vehicles or any(v not in ("integrator", "lag") for v in vehicles):
        print(f"error: --vehicles takes integrator and/or lag, got {args.vehicles!r}", file=sys.stderr)
        return 2
    import os
    print(f"bench cpu: load average {os.getloadavg()[0]:.2f} at the start", flush=True)
    cpus = {}
    for form in forms:
        for vehicle in vehicles:
            c_child0, c0, t0 = _cpu_children(), time.process_time(), time.time()
            simulate_many(jobs, params.replace(vehicle=vehicle), record_every=args.record_every,
                          workers=args.workers, compiled=(form == "compiled"))
            wall = time.time() - t0
            cpu = (time.process_time() - c0) + (_cpu_children() - c_child0)
            # a vehicle named twice (integrator,lag,integrator,lag) is timed twice: the ratios below are of the
            # sums, since one run's CPU time moves by tens of percent on a shared machine
            cpus[form, vehicle] = cpus.get((form, vehicle), 0.0) + cpu
            full = cpu * 200.0 / args.duration
            print(f"bench cpu [{form}, {vehicle}]: 3 graphs x {args.runs} runs x 2 methods, T = {args.duration:g} s, "
                  f"{args.workers} worker(s): CPU {cpu:.1f} s (wall at the current load {wall:.1f} s); "
                  f"extrapolated to T = 200 s: CPU {full:.0f} s, wall on 2 idle cores ~{full / 2:.0f} s", flush=True)
    for vehicle in vehicles:
        if ("numpy", vehicle) in cpus and ("compiled", vehicle) in cpus:
            print(f"bench cpu [{vehicle}]: numpy / compiled CPU = "
                  f"{cpus['numpy', vehicle] / cpus['compiled', vehicle]:.2f}")
    for form in forms:
        if (form, "lag") in cpus and (form, "integrator") in cpus:
            print(f"bench cpu [{form}]: lag / integrator CPU = {cpus[form, 'lag'] / cpus[form, 'integrator']:.2f} "
                  f"(summed over {vehicles.count('lag')} and {vehicles.count('integrator')} runs; target <= 1.10)")
    print(f"bench cpu: load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
