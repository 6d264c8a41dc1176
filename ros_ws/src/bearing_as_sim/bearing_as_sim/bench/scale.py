"""`python -m bearing_as_sim.bench scale`: how the system's cost grows with N, on `--graph rigid`.

For each N of --ns (default 7, 14, 28, 56, 112):
1. in-process distributed run (N Agents + World, no ROS) and centralized run: steps per second;
2. lockstep over Fast DDS (the bringup), one process per drone below N = 56 and --agents-per-process = the
   best K from step 3 at N >= 56: steps per second, the simulator's CPU per step, and the run figure's
   drawing time (figure_s);
3. realtime at 50 Hz: the agent CPU share (a composed process's CPU divided by its K) at N = 7 with K = 1
   and, at --k-probe-n drones, for each K of --ks (best_k: the cheapest); then the largest N of
   --realtime-ns holding 50 Hz with under 1% missed deadlines, with K = 1 and with best_k (the simulator's
   CPU share beside it: what bounds N), and the resident memory per agent.

`--table`: only the realtime table the quiet-machine figures are taken with: for each N of --realtime-ns and
each K of --table-ks (default 1,auto; and with --auth-too without and with signed messages) one 50 Hz run of
--realtime-duration s -> CPU per agent, of which maths (the in-process estimate: the distributed backend's CPU
per drone-step x 50 Hz; the rest is messages), the simulator's CPU, the missed-deadline rate, whether it held,
and the load average at the run's start; a markdown table and one JSON line.

Runs stop being started once the wall-time budget (--budget-s) is spent; what was skipped is null in the
JSON. Writes scale.png in --out and ends with one JSON line: n, inproc_agent_steps_per_s,
centralized_run_steps_per_s, lockstep_steps_per_s_dds, agent_cpu_fraction_50hz {k1, best, best_k},
max_n_realtime_50hz {k1, best, best_k}, rss_mb_per_agent, figure_s (+ sim_cpu_ms_per_step_lockstep).
Targets are printed, never asserted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time

from bearing_as_sim.bench.ros import bringup, mean_agent_cpu
from bearing_as_sim.bench.load import load_average, settle, verdict

TARGETS = ("inproc cost per drone-step at N = 112 within 1.5x of N = 7; with composition >= 40 drones at 50 Hz "
           "with < 1% missed deadlines; an agent <= 0.03 of a core at 50 Hz with composition")


def judged_targets(res: dict, ns: list[int], load_start: float) -> list[str]:
    """One line per target with its figure and bench.load.verdict (judged only on a quiet machine)."""
    lines = []
    sps = dict(zip(ns, res.get("inproc_agent_steps_per_s") or []))
    if sps.get(7) and sps.get(112):
        ratio = (sps[7] * 7) / (sps[112] * 112)   # cost per drone-step, 1 / (steps/s x N), at 112 over 7
        lines.append(f"target inproc cost per drone-step N=112 / N=7 <= 1.5: {ratio:.2f} -> "
                     f"{verdict(ratio <= 1.5, load_start)}")
    best = (res.get("max_n_realtime_50hz") or {}).get("best")
    lines.append(f"target >= 40 drones at 50 Hz with composition: largest N {best} -> "
                 f"{verdict(None if best is None else best >= 40, load_start)}")
    cpu = (res.get("agent_cpu_fraction_50hz") or {}).get("best")
    lines.append(f"target agent <= 0.03 of a core at 50 Hz with composition: {cpu} -> "
                 f"{verdict(None if cpu is None else cpu <= 0.03, load_start)}")
    return lines


def ints(text: str) -> list[int]:
    try:
        v = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not v or min(v) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench scale", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ns", type=ints, default=[7, 14, 28, 56, 112], help="N of steps 1-2 (default 7,14,28,56,112)")
    ap.add_argument("--realtime-ns", dest="realtime_ns", type=ints, default=[7, 14, 28, 40, 56],
                    help="N tried at 50 Hz, in order (default 7,14,28,40,56; stops at the first failure)")
    ap.add_argument("--ks", type=ints, default=[4, 7, 14], help="agents per process tried (default 4,7,14)")
    ap.add_argument("--k-probe-n", dest="k_probe_n", type=int, default=14, help="N at which K is chosen")
    ap.add_argument("--budget-s", dest="budget_s", type=float, default=1800.0,
                    help="wall-time budget [s]: no run starts after it is spent (default 1800)")
    ap.add_argument("--inproc-duration", dest="inproc_duration", type=float, default=1.0,
                    help="simulated seconds of the in-process runs (default 1)")
    ap.add_argument("--lockstep-steps", dest="lockstep_steps", type=int, default=100,
                    help="steps of each lockstep DDS run (default 100)")
    ap.add_argument("--realtime-duration", dest="realtime_duration", type=float, default=10.0,
                    help="seconds of each 50 Hz run (default 10)")
    ap.add_argument("--domain-id", dest="domain_id", type=int,
                    default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0) or 57)
    ap.add_argument("--out", default=None, help="keep the runs and scale.png here (default: a temp dir)")
    ap.add_argument("--table", action="store_true",
                    help="only the realtime table: each N of --realtime-ns x each K of --table-ks -> CPU per agent "
                         "(of which maths), simulator CPU, missed deadlines, load")
    ap.add_argument("--table-ks", dest="table_ks", type=table_ks, default=[1, "auto"],
                    help="K of the table, integers or auto (default 1,auto)")
    ap.add_argument("--auth-too", dest="auth_too", action="store_true",
                    help="the table's runs also with --auth (signed messages), side by side")
    ap.add_argument("--settle", type=seconds, default=150.0,
                    help="--table: before each run, wait up to this many seconds for the 1-minute load average to "
                         "fall to 2 (the previous run's processes keep it up after they ended; 0: do not wait; "
                         "default 150)")
    return ap


def proc_sampler(out: str):
    """A sampler for bench.ros.bringup: (monotonic time, {process name: (pid, CPU s, RSS MB)}) of the run's
    processes (processes.json), called at the start of the running phase and at each progress line."""
    from bearing_as_sim.ros.processes import cpu_seconds

    def rss_mb(pid: int):
        try:
            with open(f"/proc/{pid}/status", encoding="utf-8") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            return None
        return None

    def sample():
        try:
            with open(os.path.join(out, "processes.json"), encoding="utf-8") as fh:
                procs = json.load(fh)
        except (OSError, ValueError):
            procs = {}
        names = [k for k in procs if k == "sim" or k.startswith("drone_") or k.startswith("drones_")]
        return time.monotonic(), {k: (procs[k], cpu_seconds(procs[k]), rss_mb(procs[k])) for k in names}

    return sample


def sim_cpu_fraction(s: dict):
    if not s.get("_samples"):
        return None
    (t0, a), (t1, b) = s["_samples"]
    if "sim" not in a or "sim" not in b or None in (a["sim"][1], b["sim"][1]) or t1 <= t0:
        return None
    return (b["sim"][1] - a["sim"][1]) / (t1 - t0)


def rss_per_agent(s: dict):
    """Resident memory of the agent processes (each counted once) divided by the drones, at the last sample."""
    if not s.get("_samples"):
        return None
    _, last = s["_samples"][1]
    drones = [k for k in last if k.startswith("drone_")]
    rss = {v[0]: v[2] for k, v in last.items() if k != "sim" and v[2] is not None}
    return sum(rss.values()) / len(drones) if drones and rss else None


def realtime_run(root: str, dom: int, n: int, k: int, duration: float, auth: bool = False) -> dict:
    """One 50 Hz realtime bringup on --graph rigid with K agents per process: CPU per agent (a composed
    process's CPU over its K drones), the simulator's CPU, the missed-deadline rate, whether it holds (< 1 %
    missed, completed), RSS per agent, and the load average when it started."""
    load = load_average()
    out = os.path.join(root, f"realtime_n{n}_k{k}{'_auth' if auth else ''}")
    s = bringup(out, dom, "--n", n, "--graph", "rigid", "--mode", "realtime", "--duration", duration,
                "--agents-per-process", k, "--discovery-timeout", 120, *(["--auth"] if auth else []),
                sampler=proc_sampler(out))
    rate = s["missed_deadline_rate"]
    cpu, sim = mean_agent_cpu(s), sim_cpu_fraction(s)
    wall, steps = s.get("wall_time_s") or 0.0, s.get("steps") or 0
    answers = (s.get("latency_ms") or {}).get("count") or 0
    # per answer and per step: what a loaded machine's CPU shares hide (an agent that misses skips steps)
    return {"n": n, "k": k, "auth": auth, "cpu": cpu, "sim_cpu": sim, "missed": rate,
            "holds": bool(s["_exit"] == 0 and rate is not None and rate < 0.01), "rss": rss_per_agent(s),
            "load": load, "latency_ms": s.get("latency_ms"),
            "agent_ms_per_answer": 1e3 * cpu * wall * n / answers if cpu is not None and answers else None,
            "sim_ms_per_step": 1e3 * sim * wall / steps if sim is not None and steps else None}


def maths_per_agent(n: int, rate: float = 50.0, seconds: float = 1.0) -> float:
    """The maths' share of an agent at `rate` Hz, estimated in process: the CPU of the distributed backend's
    lockstep run (N Agents, World, in-process network: no ROS) per drone-step, times the rate."""
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines import distributed as distributed_backend

    params = Params(n=n, duration=seconds, dt=1.0 / rate)
    graph = make_graph("rigid", n)
    distributed_backend.simulate(graph, params.replace(duration=5 / rate), [0], "as")   # imports, first calls
    c0 = time.process_time()
    distributed_backend.simulate(graph, params, [0], "as")
    return (time.process_time() - c0) / (params.steps * n) * rate


def seconds(text: str) -> float:
    """`--settle`: a finite number of seconds >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--settle takes seconds, got {text!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"--settle takes a finite number of seconds >= 0, got {text}")
    return v


def table_ks(text: str) -> list:
    """`--table-ks`: comma-separated K (integers >= 1) or `auto`."""
    out = []
    for part in [p.strip() for p in text.split(",") if p.strip()]:
        if part == "auto":
            out.append(part)
            continue
        try:
            k = int(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--table-ks takes integers or 'auto', got {part!r}") from None
        if k < 1:
            raise argparse.ArgumentTypeError(f"--table-ks takes K >= 1, got {k}")
        out.append(k)
    if not out:
        raise argparse.ArgumentTypeError("--table-ks is empty")
    return out


def format_table(rows: list) -> list[str]:
    """The realtime table: N x K (x auth) -> CPU per agent (of which maths, the in-process estimate), simulator
    CPU, missed deadlines, load average at the run's start."""
    def f(v, fmt):
        return "n/a" if v is None else format(v, fmt)

    lines = ["| N | K | auth | CPU per agent | of which maths | agent ms per answer | simulator CPU | simulator ms "
             "per step | missed | holds | load |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']} | {r['k']} | {'on' if r['auth'] else 'off'} | {f(r['cpu'], '.4f')} | "
                     f"{f(r.get('maths'), '.4f')} | {f(r.get('agent_ms_per_answer'), '.2f')} | "
                     f"{f(r['sim_cpu'], '.3f')} | {f(r.get('sim_ms_per_step'), '.2f')} | "
                     f"{f(None if r['missed'] is None else 100 * r['missed'], '.2f')} % | "
                     f"{'yes' if r['holds'] else 'no'} | {f(r['load'], '.2f')} |")
    return lines


def realtime_table(args, root: str, dom: int) -> int:
    """`--table`: for each N of --realtime-ns and each K of --table-ks (and with --auth-too, without and with
    signed messages), one realtime run; prints the table and one JSON line."""
    from bearing_as_agent.process_layout import available_cores, auto_k

    cores = available_cores()
    rows, maths = [], {}
    for n in args.realtime_ns:
        maths[n] = maths_per_agent(n)
        for k in args.table_ks:
            kk = auto_k(n, cores) if k == "auto" else min(int(k), n)
            for auth in ((False, True) if args.auth_too else (False,)):
                settle(args.settle, say=lambda line: print(f"bench scale: {line}", flush=True))
                r = realtime_run(root, dom, n, kk, args.realtime_duration, auth)
                r["maths"], r["k_asked"] = maths[n], k
                rows.append(r)
                print(format_table([r])[-1], flush=True)
    print("\n".join(format_table(rows)))
    print("CPU per agent: its process's utime + stime over the running phase / K, fraction of one core; maths: "
          "the in-process estimate (bench.scale.maths_per_agent), the rest is messages; ms per answer / per step: "
          "the same CPU over the answers the simulator received / the steps it ran (comparable across loads); load: "
          f"1-minute load average at each run's start (figures are judged only at <= 2); {cores} cores")
    print(json.dumps({"realtime_table": [{k: r[k] for k in ("n", "k", "k_asked", "auth", "cpu", "maths",
                                                             "agent_ms_per_answer", "sim_cpu", "sim_ms_per_step",
                                                             "missed", "holds", "rss", "load")} for r in rows]}))
    return 0


def main(argv=None) -> int:
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines import centralized
    from bearing_as_sim.engines import distributed as distributed_backend

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    root = args.out or tempfile.mkdtemp(prefix="bench_scale_")
    os.makedirs(root, exist_ok=True)
    t_start = time.monotonic()
    dom = args.domain_id

    def budget_left() -> bool:
        return time.monotonic() - t_start < args.budget_s

    load_start = load_average()
    print(f"bench scale: runs in {root}, ROS_DOMAIN_ID {dom}, {os.cpu_count()} cores, load average "
          f"{load_start:.2f}, budget {args.budget_s:g} s", flush=True)
    if args.table:
        return realtime_table(args, root, dom)
    ns = args.ns
    res = {"n": ns, "inproc_agent_steps_per_s": [], "centralized_run_steps_per_s": [],
           "lockstep_steps_per_s_dds": [], "sim_cpu_ms_per_step_lockstep": [], "figure_s": []}

    # 1. in-process
    for n in ns:
        if not budget_left():
            res["inproc_agent_steps_per_s"].append(None)
            res["centralized_run_steps_per_s"].append(None)
            continue
        params = Params(n=n, duration=args.inproc_duration)
        graph = make_graph("rigid", n)
        t0 = time.perf_counter()
        distributed_backend.simulate(graph, params, [0], "as")
        d = params.steps / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        centralized.simulate(graph, params, [0], "as")
        c = params.steps / (time.perf_counter() - t0)
        res["inproc_agent_steps_per_s"].append(d)
        res["centralized_run_steps_per_s"].append(c)
        print(f"inproc N={n:<4d} {d:8.1f} steps/s ({1e6 / (d * n):.0f} us per drone-step); centralized "
              f"{c:8.1f} steps/s", flush=True)

    # 3a. the agent's CPU at 50 Hz: K = 1 at N = 7, then each K at --k-probe-n
    def realtime(n: int, k: int, duration: float) -> dict | None:
        if not budget_left():
            return None
        r = realtime_run(root, dom, n, k, duration)
        print(f"realtime N={n:<3d} K={k:<3d} 50 Hz: missed {100 * (r['missed'] or 0):.2f}%, agent CPU "
              f"{(r['cpu'] if r['cpu'] is not None else float('nan')):.4f}, simulator CPU "
              f"{(r['sim_cpu'] or float('nan')):.3f} of a core, load {r['load']:.2f} -> "
              f"{'holds' if r['holds'] else 'does not hold'}", flush=True)
        return r

    r1 = realtime(7, 1, args.realtime_duration)
    by_k = {}
    for k in args.ks:
        r = realtime(args.k_probe_n, k, args.realtime_duration)
        if r is not None and r["cpu"] is not None:
            by_k[k] = r
    best_k = min(by_k, key=lambda k: by_k[k]["cpu"]) if by_k else None
    res["agent_cpu_fraction_50hz"] = {"k1": r1["cpu"] if r1 else None,
                                      "best": by_k[best_k]["cpu"] if best_k else None, "best_k": best_k}
    res["rss_mb_per_agent"] = by_k[best_k]["rss"] if best_k else (r1["rss"] if r1 else None)

    # 2. lockstep over DDS
    from bearing_as_sim.cli.figures import run_figure
    import numpy as np

    for n in ns:
        k = (best_k or 1) if n >= 56 else 1
        if not budget_left():
            for key in ("lockstep_steps_per_s_dds", "sim_cpu_ms_per_step_lockstep", "figure_s"):
                res[key].append(None)
            continue
        out = os.path.join(root, f"lockstep_n{n}_k{k}")
        s = bringup(out, dom, "--n", n, "--graph", "rigid", "--mode", "lockstep", "--duration",
                    args.lockstep_steps / 100.0, "--agents-per-process", k, "--discovery-timeout", 180,
                    "--step-timeout", 10, sampler=proc_sampler(out))
        sps = s["steps_per_s"] if s["_exit"] == 0 else None
        frac = sim_cpu_fraction(s)
        ms = 1e3 * frac / sps if (frac is not None and sps) else None
        with np.load(os.path.join(out, "series.npz")) as z:
            series = {key: z[key] for key in z.files}
        t0 = time.perf_counter()
        run_figure(series, os.path.join(out, "figure_probe.png"), title=f"n={n}")
        fig = time.perf_counter() - t0
        res["lockstep_steps_per_s_dds"].append(sps)
        res["sim_cpu_ms_per_step_lockstep"].append(ms)
        res["figure_s"].append(fig)
        print(f"lockstep N={n:<4d} K={k:<3d} dds: {sps or float('nan'):.1f} steps/s, simulator CPU "
              f"{ms if ms is not None else float('nan'):.2f} ms/step "
              f"({1e3 * ms / (2 * n + 1) if ms else float('nan'):.0f} us per published measurement), "
              f"figure {fig:.2f} s", flush=True)

    # 3b. the largest N holding 50 Hz, K = 1 and best K
    maxn = {"k1": None, "best": None, "best_k": best_k}
    for label, k in (("k1", 1), ("best", best_k)):
        if k is None:
            continue
        for n in args.realtime_ns:
            r = r1 if (n == 7 and k == 1 and r1) else (by_k.get(k) if n == args.k_probe_n else None)
            r = r or realtime(n, k, args.realtime_duration)
            if r is None or not r["holds"]:
                break
            maxn[label] = n
    res["max_n_realtime_50hz"] = maxn
    write_figure(res, os.path.join(root, "scale.png"))
    print(f"figure: {os.path.join(root, 'scale.png')}; wall {time.monotonic() - t_start:.0f} s; load average "
          f"{os.getloadavg()[0]:.2f}")
    print(f"targets (reported, not asserted): {TARGETS}")
    for line in judged_targets(res, ns, load_start):
        print(line)
    res["load_average_start"] = load_start
    res["load_average_end"] = load_average()
    print(json.dumps({k: res[k] for k in ("n", "inproc_agent_steps_per_s", "centralized_run_steps_per_s",
                                          "lockstep_steps_per_s_dds", "agent_cpu_fraction_50hz",
                                          "max_n_realtime_50hz", "rss_mb_per_agent", "figure_s",
                                          "sim_cpu_ms_per_step_lockstep")}))
    return 0


def write_figure(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    n = res["n"]
    for key, label in (("inproc_agent_steps_per_s", "in-process distributed"),
                       ("centralized_run_steps_per_s", "centralized"), ("lockstep_steps_per_s_dds", "lockstep DDS")):
        pts = [(a, b) for a, b in zip(n, res[key]) if b]
        if pts:
            ax[0].loglog(*zip(*pts), "o-", label=label)
            ax[1].loglog([a for a, _ in pts], [1e6 / (a * b) for a, b in pts], "o-", label=label)
    ax[0].set(xlabel="N", ylabel="steps / s", title="throughput")
    ax[1].set(xlabel="N", ylabel="us per drone-step", title="cost per drone-step")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
