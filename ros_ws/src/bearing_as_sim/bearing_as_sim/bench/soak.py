"""`python -m bearing_as_sim.bench soak --n 40 --minutes 10`: one long realtime bringup, and what it held.

One realtime run (50 Hz by default, `--graph rigid`, `--agents-per-process auto` unless told) for --minutes;
while it runs, a progress line every --every seconds (simulated time, missed deadlines so far, the agents'
and the simulator's resident memory and CPU since the start, the load average). At the end: the
missed-deadline rate, the step latency p50 / p99 / max (from publishing a step's measurements to each answer),
the resident memory (RSS) of the agent processes and of the simulator at the start and at the end of the
running phase, the CPU per agent and of the simulator, the load average at the start and the end, then one
verdict line and one JSON line.

The verdict: the run holds when it completed with under 1 % of deadlines missed; it is judged only when the
load average at the start was at most 2 (bench.load). Memory growth is reported, not judged: the simulator
keeps the recorded series (every 0.1 s of simulated time) and the latency samples, which grow with the run.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

from bearing_as_sim.bench.load import load_average, verdict

HOLDS_BELOW = 0.01   # missed-deadline rate under which a realtime run holds (the bringup's keep-up rule)


def positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
        return v
    return parse


def build_parser() -> argparse.ArgumentParser:
    from bearing_as_sim.cli.common import CliParser

    ap = CliParser(prog="python -m bearing_as_sim.bench soak", description=__doc__,
                   formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=positive(int), default=40, help="drones (default 40)")
    ap.add_argument("--minutes", type=positive(float), default=10.0, help="length of the run (default 10)")
    ap.add_argument("--rate", type=positive(float), default=50.0, help="control rate [Hz] (default 50)")
    ap.add_argument("--graph", default="rigid", help="bringup --graph (default rigid)")
    ap.add_argument("--agents-per-process", dest="k", default="auto", help="K, or auto (default auto)")
    ap.add_argument("--every", type=positive(float), default=30.0, help="seconds between progress lines (30)")
    ap.add_argument("--auth", action="store_true", help="signed messages (bringup --auth)")
    ap.add_argument("--domain-id", dest="domain_id", type=int,
                    default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0) or 57)
    ap.add_argument("--out", default=None, help="keep the run's folder here (default: a temp dir)")
    return ap


# ------------------------------------------------------------------------------------------ the report
def memory(sample: dict) -> tuple:
    """(agent processes' RSS summed, simulator RSS) in MB from one bench.scale.proc_sampler sample's processes
    ({name: (pid, cpu s, rss MB)}; each process once: a composed process is listed under every drone)."""
    agents = {v[0]: v[2] for k, v in sample.items() if k != "sim" and v[2] is not None}
    sim = sample.get("sim", (None, None, None))[2]
    return (sum(agents.values()) if agents else None), sim


def cpu_fractions(first, last, n: int) -> tuple:
    """(CPU per agent, simulator CPU) as fractions of one core between two samples (t, {name: (pid, cpu, rss)});
    the agents' CPU is their processes' summed (each once) over the n drones."""
    (t0, a), (t1, b) = first, last
    if t1 <= t0:
        return None, None

    def per_pid(s):
        return {v[0]: v[1] for k, v in s.items() if k != "sim" and v[1] is not None}

    pa, pb = per_pid(a), per_pid(b)
    common = set(pa) & set(pb)
    agent = sum(pb[p] - pa[p] for p in common) / (t1 - t0) / n if common else None
    sa, sb = a.get("sim", (None, None))[1], b.get("sim", (None, None))[1]
    sim = (sb - sa) / (t1 - t0) if None not in (sa, sb) else None
    return agent, sim


def soak_report(summary: dict, first, last, load_start: float, load_end: float) -> dict:
    """The soak's figures from the bringup's summary.json and the first and last process samples (None: the run
    never reached its running phase)."""
    lat = summary.get("latency_ms") or {}
    rep = {"n": summary.get("n"), "status": summary.get("status"), "steps": summary.get("steps"),
           "wall_time_s": summary.get("wall_time_s"), "missed_deadline_rate": summary.get("missed_deadline_rate"),
           "latency_ms": {k: lat.get(k) for k in ("p50", "p99", "max")},
           "sim_overruns": summary.get("sim_overruns"), "load_average_start": load_start,
           "load_average_end": load_end, "rss_mb": None, "cpu_per_agent": None, "sim_cpu": None,
           "agent_processes": len({a.get("pid") for a in summary.get("agents") or []}) or None}
    if first is not None and last is not None:
        a0, s0 = memory(first[1])
        a1, s1 = memory(last[1])
        rep["rss_mb"] = {"agents_start": a0, "agents_end": a1, "sim_start": s0, "sim_end": s1}
        rep["cpu_per_agent"], rep["sim_cpu"] = cpu_fractions(first, last, int(summary.get("n") or 1))
    return rep


def holds(rep: dict) -> bool | None:
    rate = rep.get("missed_deadline_rate")
    if rate is None:
        return None
    return rep.get("status") == "completed" and rate < HOLDS_BELOW


def _f(v, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)


def verdict_line(rep: dict, k: int) -> str:
    """One line: what the soak held, and whether that may be judged (bench.load.verdict)."""
    lat, rss = rep["latency_ms"], rep["rss_mb"] or {}
    rate = rep.get("missed_deadline_rate")
    ok = holds(rep)
    return (f"soak N={rep['n']} K={k} {_f(rep['wall_time_s'], '.0f')} s: missed "
            f"{_f(None if rate is None else 100 * rate, '.2f')} %, latency p50 {_f(lat['p50'], '.1f')} / p99 "
            f"{_f(lat['p99'], '.1f')} / max {_f(lat['max'], '.1f')} ms, RSS agents {_f(rss.get('agents_start'), '.0f')}"
            f" -> {_f(rss.get('agents_end'), '.0f')} MB, simulator {_f(rss.get('sim_start'), '.0f')} -> "
            f"{_f(rss.get('sim_end'), '.0f')} MB, CPU per agent {_f(rep['cpu_per_agent'], '.3f')}, simulator "
            f"{_f(rep['sim_cpu'], '.2f')} of a core -> {'holds' if ok else 'does not hold'} "
            f"(< 1 % missed: {verdict(ok, rep['load_average_start'])})")


# ------------------------------------------------------------------------------------------------ main
def main(argv=None) -> int:
    from bearing_as_agent.process_layout import available_cores, parse_k
    from bearing_as_sim.cli.common import CliError

    try:
        args = build_parser().parse_args(argv)
        k, auto = parse_k(args.k, args.n, available_cores())
    except SystemExit as exc:     # --help
        return int(exc.code or 0)
    except (CliError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from bearing_as_sim.bench.ros import bringup
    from bearing_as_sim.bench.scale import proc_sampler

    out = args.out or tempfile.mkdtemp(prefix="bench_soak_")
    seconds = 60.0 * args.minutes
    load_start = load_average()
    print(f"bench soak: N={args.n} K={k}{' (auto)' if auto else ''} {args.graph} {args.rate:g} Hz for "
          f"{seconds:g} s in {out}, ROS_DOMAIN_ID {args.domain_id}, {os.cpu_count()} cores, load average "
          f"{load_start:.2f}", flush=True)
    sample = proc_sampler(out)
    first, t_print = [], [0.0]

    def on_line(line: str) -> None:
        """Progress: every --every seconds, from the bringup's progress lines (one a second)."""
        if line.startswith("discovery done"):
            first.append(sample())
            print("running", flush=True)
            return
        if not (first and line.startswith("t=")) or time.monotonic() - t_print[0] < args.every:
            return
        t_print[0] = time.monotonic()
        now = sample()
        a_rss, s_rss = memory(now[1])
        cpu_a, cpu_s = cpu_fractions(first[0], now, args.n)
        missed = line.split("missed=")[-1].strip() if "missed=" in line else "?"
        print(f"{line.split()[0]} missed={missed} RSS agents {_f(a_rss, '.0f')} MB sim {_f(s_rss, '.0f')} MB; "
              f"CPU per agent {_f(cpu_a, '.3f')} sim {_f(cpu_s, '.2f')}; load {load_average():.2f}", flush=True)

    flags = ["--auth"] if args.auth else []
    try:
        s = bringup(out, args.domain_id, "--n", args.n, "--graph", args.graph, "--mode", "realtime", "--rate",
                    args.rate, "--duration", seconds, "--agents-per-process", k, "--discovery-timeout", 180,
                    "--no-figure", *flags, timeout=seconds + 600, sampler=sample, on_line=on_line)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    samples = s.get("_samples") or (None, None)
    rep = soak_report(s, samples[0], samples[1], load_start, load_average())
    rep["k"] = k
    print(verdict_line(rep, k))
    print(json.dumps(rep))
    return 0 if s.get("_exit") == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
