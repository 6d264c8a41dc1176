"""Fidelity of the distributed backend against the centralized one, run for run:
`python -m bearing_as_sim.bench fidelity [--runs 10] [--graphs line,cycle,rbr] [--rounds 1] ...`

For each graph and method, the same seeds (run r = seed s + r) go through both backends. Prints and writes
(--out, default results/fidelity) fidelity.json and fidelity.md with, per graph/method: the mean final
lambda4, estimation and formation errors of each backend and their relative gaps (mean over runs of the
distributed minus centralized, relative to the centralized mean), whether AS beats CLF-only in both, and
the accuracy of the distributed estimates over time (lambda4_hat relative error, v4 alignment, QP-sum
consensus error; medians over runs at a few instants). With --rounds-table R1,R2,... it also runs the first
graph's AS runs at each number of rounds (wall time per run = cost).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.distributed.config import DistParams
from bearing_as_sim.cli import common as cli_common

KEYS = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed")


def build_parser():
    p = cli_common.CliParser(prog="python -m bearing_as_sim.bench fidelity", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--graphs", default="line,cycle,rbr")
    p.add_argument("--methods", default="as,clf")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    cli_common.add_horizon_arguments(p)
    p.add_argument("--rounds", type=int, default=None)
    p.add_argument("--drop", type=float, default=0.0)
    p.add_argument("--delay", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--rounds-table", dest="rounds_table", default="", metavar="R1,R2,...")
    p.add_argument("--table-runs", dest="table_runs", type=int, default=3)
    p.add_argument("--table-only", dest="table_only", action="store_true",
                   help="only the rounds table (on the first graph)")
    p.add_argument("--out", default="results/fidelity")
    return p


def main(argv=None) -> int:
    return cli_common.run_cli(_main, argv)


def _accuracy(d, t):
    """Median over runs of the estimate errors at a few instants."""
    out = {}
    for frac in (0.05, 0.25, 0.5, 1.0):
        k = min(len(t) - 1, int(round(frac * (len(t) - 1))))
        rel = np.abs(d["lambda4_hat"][:, k] - d["lambda4"][:, k]) / np.abs(d["lambda4"][:, k])
        out[f"t={t[k]:g}"] = {"lambda4_hat_rel_err": float(np.median(rel)),
                              "v4_alignment": float(np.median(d["v4_alignment"][:, k])),
                              "v4_cluster_alignment": float(np.median(d["v4_cluster_alignment"][:, k])),
                              "consensus_error": float(np.median(d["consensus_error"][:, k]))}
    return out


def _write(out, report, lines):
    """Write what is done so far (a long run can be stopped and still leave its results)."""
    with open(os.path.join(out, "fidelity.json"), "w") as f:
        json.dump(report, f, indent=1, default=float)
    with open(os.path.join(out, "fidelity.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def _main(argv) -> int:
    from bearing_as_sim.engines import centralized
    from bearing_as_sim.engines import distributed as distributed_backend

    a = build_parser().parse_args(argv)
    params = cli_common.horizon_params(a)
    dist = DistParams() if a.rounds is None else DistParams(rounds=a.rounds)
    seeds = list(range(a.seed, a.seed + a.runs))
    graphs = [make_graph(g, params.n) for g in a.graphs.split(",")]
    methods = a.methods.split(",")
    os.makedirs(a.out, exist_ok=True)
    report = {"params": params.to_dict(), "dist": dist.__dict__, "seeds": seeds, "drop": a.drop,
              "delay": a.delay, "results": {}}
    jobs = [] if a.table_only else [(g, m, seeds) for g in graphs for m in methods]
    t0 = time.perf_counter()
    cent = centralized.simulate_many(jobs, params, workers=a.workers) if jobs else []
    print(f"centralized: {time.perf_counter() - t0:.1f} s for {len(jobs) * len(seeds)} runs", flush=True)
    lines = ["| graph | method | lambda4(T) cent | dist | gap | est.err(T) cent | dist | gap | "
             "form.err(T) cent | dist | gap | peak speed cent | dist |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    means = {}
    for (g, m, _), c in zip(jobs, cent):
        t0 = time.perf_counter()
        d = distributed_backend.simulate(g, params, seeds, m, dist=dist, drop=a.drop, delay=a.delay,
                                         workers=a.workers)
        wall = time.perf_counter() - t0
        row = {"wall_s_distributed": wall}
        cells = [g.name, m]
        for key in KEYS:
            cm, dm = float(np.mean(c[key])), float(np.mean(d[key]))
            gap = (dm - cm) / abs(cm)
            per_run = (np.asarray(d[key]) - np.asarray(c[key])) / np.abs(np.asarray(c[key]))
            row[key] = {"centralized": cm, "distributed": dm, "gap": gap,
                        "per_run_gap_median": float(np.median(per_run)),
                        "per_run_abs_gap_max": float(np.max(np.abs(per_run)))}
            cells += [f"{cm:.4g}", f"{dm:.4g}"] + ([f"{100 * gap:+.1f}%"] if key != "peak_speed" else [])
            means[(g.name, m, key)] = (cm, dm)
        row["accuracy"] = _accuracy(d, d["t"])
        row["rejected"] = int(np.sum(d["rejected_count"]))
        row["dropped"] = int(np.sum(d["dropped_count"]))
        report["results"].setdefault(g.name, {})[m] = row
        lines.append("| " + " | ".join(cells) + " |")
        print(lines[-1], f"({wall:.0f} s)", flush=True)
        _write(a.out, report, lines)
    lines.append("")
    lines.append("| graph | AS beats CLF-only? (centralized) | (distributed) |")
    lines.append("|---|---|---|")
    for g in graphs:
        if {"as", "clf"} <= set(methods) and not a.table_only:
            verdict = []
            for side in (0, 1):
                s = [means[(g.name, "as", "lambda4_final")][side] > means[(g.name, "clf", "lambda4_final")][side],
                     means[(g.name, "as", "estimation_error_final")][side]
                     < means[(g.name, "clf", "estimation_error_final")][side],
                     means[(g.name, "as", "formation_error_final")][side]
                     < means[(g.name, "clf", "formation_error_final")][side]]
                verdict.append("lambda4 %s, est %s, form %s" % tuple("yes" if v else "no" for v in s))
            lines.append(f"| {g.name} | {verdict[0]} | {verdict[1]} |")
            report["results"][g.name]["as_beats_clf"] = verdict
    if a.rounds_table:
        g = graphs[0]
        tseeds = seeds[: a.table_runs]
        c = centralized.simulate(g, params, tseeds, "as")
        lines += ["", f"Rounds per step, AS on {g.name}, {len(tseeds)} runs (centralized: lambda4(T) "
                      f"{np.mean(c['lambda4_final']):.4g}, est {np.mean(c['estimation_error_final']):.4g}, "
                      f"form {np.mean(c['formation_error_final']):.4g})", "",
                  "| rounds | lambda4(T) | est.err(T) | form.err(T) | peak speed | v4 cluster align (median) | "
                  "wall s / run | messages / drone / s |", "|---|---|---|---|---|---|---|---|"]
        report["rounds_table"] = []
        for R in [int(x) for x in a.rounds_table.split(",")]:
            t0 = time.perf_counter()
            d = distributed_backend.simulate(g, params, tseeds, "as", dist=dist.replace(rounds=R),
                                             workers=a.workers)
            wall = (time.perf_counter() - t0) / len(tseeds) * min(a.workers, len(tseeds))
            entry = {"rounds": R, "wall_s_per_run": wall,
                     **{k: float(np.mean(d[k])) for k in KEYS},
                     "v4_cluster_alignment": float(np.median(d["v4_cluster_alignment"])),
                     "accuracy": _accuracy(d, d["t"])}
            report["rounds_table"].append(entry)
            lines.append(f"| {R} | {entry['lambda4_final']:.4g} | {entry['estimation_error_final']:.4g} | "
                         f"{entry['formation_error_final']:.4g} | {entry['peak_speed']:.3g} | "
                         f"{entry['v4_cluster_alignment']:.3f} | {wall:.1f} | {R / params.dt:.0f} |")
            print(lines[-1], flush=True)
            _write(a.out, report, lines)
    text = "\n".join(lines)
    print(text)
    with open(os.path.join(a.out, "fidelity.json"), "w") as f:
        json.dump(report, f, indent=1, default=float)
    with open(os.path.join(a.out, "fidelity.md"), "w") as f:
        f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
