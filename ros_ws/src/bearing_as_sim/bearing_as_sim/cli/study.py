"""Which mode localizes: `python -m bearing_as_sim.study` (batched centralized simulator).

Cells: every graph x step dt x method (AS, CLF-only) x task x profile x sensor, from the same seeds. Tasks:
  oriented   the paper's task (fixed desired formation, fixed orientation);
  yaw-free   the orientation about z is free (docs/method.md, "Formation tasks");
  rotating   the paper's task against a reference rotating at W rad/s about z (feed-forward + QP/CLF).
Profiles:
  paper      the paper's parameters (no speed limit, exact bearings);
  realistic  u_max = 1 m/s and 0.01 rad of bearing noise;
  vehicle    the realistic profile flown by the `lag` vehicle with its defaults fitted to RotorPy's Crazyflie
             (docs/method.md, "Vehicle models"), with the vehicle's safety filter (not in the default study:
             --profiles vehicle).
Every cell reports, besides the errors, min_distance (smallest pairwise distance over the run),
below_ds_steps (steps with a pair closer than D_s), the command's chatter and the flown acceleration's peak
and mean (accel_peak, accel_mean [m/s^2]).
Sensors (--fovs, --sensing-ranges): every cell above for each camera field of view F [deg] and range R_s [m]
(docs/method.md, "Sensing constraints"); the default is the paper's omnidirectional, unlimited sensor only.
A sweep (any other camera) defaults to the tasks oriented,yaw-free and the paper profile, since it multiplies
the cells by the number of cameras (--tasks and --profiles still choose); all limited cameras of a (profile,
dt, task) run as one batch, the paper's sensor as another (its cells are the default study's exactly).
Each cell carries `fov`, `sensing_range`, `sensing_edges_mean` (edges seen in either direction, mean over
the recorded times) and `rigid_fraction` (fraction of the recorded times at which the sensing framework is
infinitesimally bearing rigid), each as {"mean", "std"} across runs. With F = 360, R_s = 0 the engine records
no sensing series (its bit-identical path): every edge is seen at every time, so sensing_edges_mean is the
graph's number of edges, and rigid_fraction is the rank test of the whole graph at each run's final true
positions (at generic positions: 0 for the cycle, 1 for rbr and the complete graph).
CLF-only with the rotating task is the scripted-motion baseline: it excites the bearings with no
eigenvector at all. Every AS cell is paired by seed with CLF-only of the same task (`paired_vs_clf`) and
with CLF-only rotating (`paired_vs_rotating_clf`).

AS laws (--as-laws paper,smooth; docs/method.md, "Smooth active sensing"): one AS cell per law, each with the
key `as_law` (None for CLF-only) and paired with the same CLF-only cells; the smooth law's AS runs are a batch of
their own (the law is a parameter of the whole batch). --clf-only-tasks names tasks on which only CLF-only runs
(e.g. rotating: the scripted-rotation baseline without its AS cells).

Writes into --out: study.json (schema 1), study.md (the table) and study.png.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

from bearing_as_agent.core.graphs import bearing_rank
from bearing_as_agent.core.params import AS_LAWS, YAW_LAWS, ParamError, Params
from bearing_as_agent.core.sensing import Camera
from bearing_as_sim.cli import backends, cluster
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError, comma_list
from bearing_as_sim.cli.provenance import provenance
from bearing_as_sim.cli.results_io import Staging, write_json
from bearing_as_sim.cli.stats import stat
from bearing_as_sim.engines.contract import default_record_every

SCHEMA = 1
TASKS = ("oriented", "yaw-free", "rotating")
PROFILES = {"paper": {}, "realistic": {"u_max": 1.0, "bearing_noise": 0.01},
            "vehicle": {"u_max": 1.0, "bearing_noise": 0.01, "vehicle": "lag"}}
DEFAULT_PROFILES = ("paper", "realistic")
# A sensor sweep (any camera other than the default one) multiplies the cells by the number of cameras; its
# defaults keep the comparison it is for (CLF-only against AS, oriented and yaw-free, at both steps) within
# about half an hour on two cores. --tasks and --profiles still choose anything.
SWEEP_TASKS = ("oriented", "yaw-free")
SWEEP_PROFILES = ("paper",)
UNLIMITED = (360.0, 0.0)   # the paper's sensor: omnidirectional, unlimited range
# W of the rotating task: the 2 m circle's rim then moves at 0.2 m/s, a fifth of the realistic profile's
# speed limit (room left for the formation task), and the formation turns about 3 times in T = 200 s.
DEFAULT_ROTATION_RATE = 0.1
CELL_STATS = ("estimation_error_final", "formation_error_final", "formation_error_yawfree_final", "lambda4_final",
              "peak_speed", "chatter", "min_distance", "below_ds_steps", "accel_peak", "accel_mean")


def build_parser():
    p = cli_common.CliParser(prog="python -m bearing_as_sim.study", description=__doc__,
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--graphs", default="line,cycle,rbr", help="graphs (default: line,cycle,rbr)")
    p.add_argument("--runs", type=int, default=50, help="seeds per cell (default: 50)")
    p.add_argument("--dts", default="0.01,0.0025", metavar="H1,H2", help="steps [s] (default: 0.01,0.0025)")
    p.add_argument("--duration", type=float, default=200.0, help="horizon T [s] (default: 200)")
    p.add_argument("--seed", type=int, default=0, help="first seed; run r uses seed + r (default: 0)")
    p.add_argument("--out", default=os.path.join("results", "study"), help="output folder (default: results/study)")
    p.add_argument("--profiles", default=None,
                   help=f"profiles among {', '.join(PROFILES)} (default: paper,realistic; with a sensor sweep: "
                        f"paper)")
    p.add_argument("--tasks", default=None,
                   help=f"tasks (default: {','.join(TASKS)}; with a sensor sweep: {','.join(SWEEP_TASKS)})")
    p.add_argument("--rotation-rate", dest="rotation_rate", type=float, default=DEFAULT_ROTATION_RATE,
                   help=f"W of the rotating task [rad/s] (default: {DEFAULT_ROTATION_RATE:g})")
    p.add_argument("--fovs", default="360", metavar="F1,F2",
                   help="camera fields of view F [deg], in (0, 360] (default: 360, omnidirectional)")
    p.add_argument("--sensing-ranges", dest="sensing_ranges", default="0", metavar="R1,R2",
                   help="sensing ranges R_s [m], 0 = unlimited (default: 0)")
    p.add_argument("--yaw-laws", dest="yaw_laws", default=YAW_LAWS[0], metavar="L1,L2",
                   help=f"AS's heading laws with a limited camera, among {', '.join(YAW_LAWS)} (default: "
                        f"{YAW_LAWS[0]}); CLF-only always aims at the neighbours' centroid")
    p.add_argument("--as-laws", dest="as_laws", default=AS_LAWS[0], metavar="L1,L2",
                   help=f"AS's laws, among {', '.join(AS_LAWS)} (default: {AS_LAWS[0]}); one AS cell per law")
    p.add_argument("--clf-only-tasks", dest="clf_only_tasks", default="", metavar="T1,T2",
                   help="tasks on which only CLF-only runs, no AS cell (default: none), e.g. rotating")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="processes the runs are split over (default: min(2, CPUs))")
    cluster.add_arguments(p)
    p.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    p.add_argument("--no-figures", dest="figures", action="store_false", help="skip study.png")
    return p


def _number(item: str, flag: str) -> float:
    try:
        return float(item)
    except ValueError:
        raise CliError(f"{flag}: {item!r} is not a number") from None


def _cameras(fovs, ranges) -> dict:
    """{(F, R_s): Camera} of every sensor, each checked once, by making its Camera (one-line error naming the
    flag)."""
    flags = {"fov": "--fovs", "sensing_range": "--sensing-ranges"}
    try:
        return {(f, r): Camera(f, r) for f in fovs for r in ranges}
    except ParamError as exc:
        raise CliError(f"{flags.get(exc.field, '--fovs')}: {exc}") from None


def parse_args(argv):
    a = build_parser().parse_args(argv)
    if a.runs < 1:
        raise CliError(f"--runs must be at least 1, got {a.runs}")
    if a.seed < 0:
        raise CliError(f"--seed must be non-negative, got {a.seed}")
    if a.workers < 1:
        raise CliError(f"--workers must be at least 1, got {a.workers}")
    if not math.isfinite(a.rotation_rate) or a.rotation_rate == 0.0:
        raise CliError(f"--rotation-rate must be a finite non-zero number, got {a.rotation_rate}")
    names = comma_list(a.graphs, "--graphs", [g for g in cli_common.GRAPH_NAMES if g != "custom"])
    graphs = cli_common.build_graphs(names, Params().n, None)
    dts = [_number(x, "--dts") for x in comma_list(a.dts, "--dts")]
    fovs = [_number(x, "--fovs") for x in comma_list(a.fovs, "--fovs")]
    ranges = [_number(x, "--sensing-ranges") for x in comma_list(a.sensing_ranges, "--sensing-ranges")]
    cameras = _cameras(fovs, ranges)
    sweep = any(s != UNLIMITED for s in cameras)
    profiles = a.profiles or ",".join(SWEEP_PROFILES if sweep else DEFAULT_PROFILES)
    tasks = a.tasks or ",".join(SWEEP_TASKS if sweep else TASKS)
    opts = dict(runs=a.runs, dts=dts, fovs=fovs, sensing_ranges=ranges, duration=a.duration, seed=a.seed,
                out=a.out, workers=a.workers, profiles=comma_list(profiles, "--profiles", list(PROFILES)),
                tasks=comma_list(tasks, "--tasks", TASKS), rotation_rate=a.rotation_rate, progress=a.progress,
                figures=a.figures, yaw_laws=comma_list(a.yaw_laws, "--yaw-laws", YAW_LAWS), cameras=cameras,
                as_laws=comma_list(a.as_laws, "--as-laws", AS_LAWS),
                clf_only_tasks=comma_list(a.clf_only_tasks, "--clf-only-tasks", TASKS) if a.clf_only_tasks else [],
                **cluster.options(a))
    opts["base"] = Params(duration=a.duration)
    opts["cells"] = cells = {}
    for prof in opts["profiles"]:
        for dt in dts:
            for task in opts["tasks"]:
                for law in dict.fromkeys([YAW_LAWS[0], *opts["yaw_laws"]]):
                    for as_law in dict.fromkeys([AS_LAWS[0], *opts["as_laws"]]):
                        cells[(prof, dt, task, law, as_law)] = cell_params(opts, prof, dt, task, law, as_law)
    for p in cells.values():
        cli_common.check_whole_steps(p)
    if os.path.exists(a.out) and not os.path.isdir(a.out):
        raise CliError(f"--out {a.out!r} exists and is not a folder")
    return graphs, opts


def cell_params(opts: dict, profile: str, dt: float, task: str, yaw_law: str = YAW_LAWS[0],
                as_law: str = AS_LAWS[0]) -> Params:
    """The parameters of one (profile, dt, task, AS heading law, AS law) cell, from the study's base parameters
    (the cameras travel with the jobs)."""
    task_fields = {"oriented": {}, "yaw-free": {"formation_task": "yaw-free"},
                   "rotating": {"rotation_rate": opts["rotation_rate"]}}[task]
    return opts["base"].replace(dt=dt, seed=opts["seed"], yaw_law=yaw_law, as_law=as_law, **PROFILES[profile],
                                **task_fields)


# ---------------------------------------------------------------------------------------- statistics
def task_formation_error(task: str, res: dict) -> np.ndarray:
    """The formation error that task aims at: the oriented one for the paper's task, the one after the best
    rotation about z for the yaw-free and the rotating tasks (their formations turn on purpose)."""
    return np.asarray(res["formation_error_final" if task == "oriented" else "formation_error_yawfree_final"])


def mean_sem(x) -> dict:
    x = np.asarray(x, dtype=float)
    sem = float(np.std(x, ddof=1) / math.sqrt(x.size)) if x.size > 1 else None
    return {"mean": float(np.mean(x)), "sem": sem}


def paired(res: dict, task: str, base: dict, base_task: str) -> dict:
    """AS run r against the baseline's run r (same seed): differences are AS - baseline (negative: AS lower);
    wins = runs whose AS estimation error is lower."""
    both_rot_free = task != "oriented" or base_task != "oriented"
    fe = (lambda t, r: np.asarray(r["formation_error_yawfree_final"])) if both_rot_free else task_formation_error
    est = np.asarray(res["estimation_error_final"]) - np.asarray(base["estimation_error_final"])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.asarray(res["lambda4_final"]) / np.asarray(base["lambda4_final"])
    return {"baseline": {"method": "clf", "task": base_task},
            "lambda4_ratio_median": float(np.median(ratio)),
            "estimation_error_diff": mean_sem(est),
            "formation_error_diff": mean_sem(fe(task, res) - fe(base_task, base)),
            "wins": int(np.sum(est < 0))}


def sensing_stats(res: dict, edges: np.ndarray | None) -> dict:
    """sensing_edges_mean and rigid_fraction as {"mean", "std"}: from the engine's records (limited sensing),
    or, for the default sensor (no records: every edge is seen at every time), the graph's number of edges
    and the rank test of the whole graph at each run's final true positions."""
    if "rigid_fraction" in res:
        return {key: stat(res[key]) for key in ("sensing_edges_mean", "rigid_fraction")}
    p = np.asarray(res["p_final"])
    n = p.shape[-2]
    rigid = [float(bearing_rank(edges, n, p[r][None]) == 3 * n - 4) for r in range(p.shape[0])]
    return {"sensing_edges_mean": stat(np.full(p.shape[0], float(len(edges)))), "rigid_fraction": stat(rigid)}


CLF_KEY = ("clf", None, None)


def make_cells(results: dict, opts: dict, edges: dict | None = None) -> list[dict]:
    """results[(profile, dt, task, fov, sensing_range)][graph][(method, yaw_law, as_law)] -> the cells of
    study.json (yaw_law: AS's heading law with a limited camera, else None; as_law: AS's law, None for CLF-only); `edges` {graph: (M, 2)} for the default
    sensor's sensing statistics (sensing_stats). A cell's `yaw_law` is its heading law: None without a
    heading (the paper's sensor), "centroid" for CLF-only."""
    cells = []
    for (profile, dt, task, fov, rs), by_graph in results.items():
        limited = (fov, rs) != UNLIMITED
        for graph, by_method in by_graph.items():
            for (method, law, as_law), res in by_method.items():
                cell = {"graph": graph, "dt": dt, "method": method, "task": task, "profile": profile,
                        "fov": fov, "sensing_range": rs, "runs": int(np.asarray(res["lambda4_final"]).size),
                        "yaw_law": (law if method == "as" else "centroid") if limited else None,
                        "as_law": as_law}
                for key in CELL_STATS:
                    cell[key] = stat(res[key])
                # safety is a worst case: the smallest pairwise distance of any run of the cell
                cell["min_distance_worst"] = float(np.min(res["min_distance"]))
                cell.update(sensing_stats(res, None if edges is None else edges.get(graph)))
                cell["paired_vs_clf"] = (paired(res, task, by_method[CLF_KEY], task)
                                         if method == "as" and CLF_KEY in by_method else None)
                rot = results.get((profile, dt, "rotating", fov, rs), {}).get(graph, {}).get(CLF_KEY)
                cell["paired_vs_rotating_clf"] = paired(res, task, rot, "rotating") \
                    if method == "as" and rot is not None else None
                cells.append(cell)
    return cells


# ---------------------------------------------------------------------------------------- outputs
def _pm(s: dict, fmt: str = "{:.3g}") -> str:
    return "n/a" if s["mean"] is None else fmt.format(s["mean"]) + ("" if s["std"] is None else " ± " + fmt.format(s["std"]))


def _min(x) -> str:
    return "n/a" if x is None else f"{x:.4f}"


def _diff(p) -> str:
    if p is None:
        return ""
    d = p["estimation_error_diff"]
    return f"{d['mean']:+.3f}" + ("" if d["sem"] is None else f" ± {d['sem']:.3f}") + f" ({p['wins']})"


def _method_label(c: dict) -> str:
    if c["method"] != "as":
        return "CLF-only"
    name = "AS" if c.get("as_law") in (None, AS_LAWS[0]) else f"AS {c['as_law']}"
    return name if c.get("yaw_law") in (None, "gradient") else f"{name}, {c['yaw_law']} yaw"


def format_table(cells: list[dict]) -> str:
    """The markdown table of study.md: one row per cell."""
    head = ("| graph | profile | dt | task | method | est. err(T) [m] | task form. err(T) [m] | λ4(T) | peak |u| "
            "| chatter | min dist, worst run [m] | steps < D_s | Δest vs CLF same task (wins) | Δest vs CLF rotating (wins) |")
    sensors = any(c.get("fov", 360.0) < 360.0 or c.get("sensing_range", 0.0) > 0.0 for c in cells)
    if sensors:   # a sensor sweep: the camera and its sensing framework, as four more columns
        head += " F [deg] | R_s [m] | sensing edges | rigid fraction |"
    rows = [head, "|" + "---|" * (18 if sensors else 14)]
    for c in cells:
        fe = c["formation_error_final" if c["task"] == "oriented" else "formation_error_yawfree_final"]
        rows.append(f"| {c['graph']} | {c['profile']} | {c['dt']:g} | {c['task']} | "
                    f"{_method_label(c)} | {_pm(c['estimation_error_final'])} | "
                    f"{_pm(fe)} | {_pm(c['lambda4_final'])} | {_pm(c['peak_speed'])} | "
                    f"{_pm(c['chatter'], '{:.2g}')} | {_min(c.get('min_distance_worst'))} | "
                    f"{_pm(c['below_ds_steps']) if c.get('below_ds_steps') else 'n/a'} | {_diff(c['paired_vs_clf'])} | "
                    f"{_diff(c['paired_vs_rotating_clf'])} |")
        if sensors:
            rows[-1] += (f" {c['fov']:g} | {c['sensing_range']:g} | {_pm(c['sensing_edges_mean'])} | "
                         f"{_pm(c['rigid_fraction'], '{:.2f}')} |")
    return "\n".join(rows)


COLORS = {"CLF-only": "tab:orange", "AS": "tab:blue"}
TASK_ABBR = {"oriented": "orient.", "yaw-free": "yaw-free", "rotating": "rotat."}   # sweep panels' ticks


def study_figure(cells: list[dict], path: str) -> None:
    """Final estimation error (mean ± std) per cell: one panel per (profile, graph), bars by task and dt."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    profiles = sorted({c["profile"] for c in cells}, key=list(PROFILES).index)
    graphs = list(dict.fromkeys(c["graph"] for c in cells))
    groups = list(dict.fromkeys((c["task"], c["dt"], c.get("fov", 360.0), c.get("sensing_range", 0.0))
                                for c in cells))
    sweep = len({g[2:] for g in groups}) > 1
    series = list(dict.fromkeys(sorted((_method_label(c) for c in cells), key=lambda m: (m != "CLF-only", m != "AS"))))
    width = 0.8 / len(series)
    if sweep:   # many groups per panel: one wide panel per row, (profile, graph) down the page
        fig, axes = plt.subplots(len(profiles) * len(graphs), 1, squeeze=False, sharey=True,
                                 figsize=(max(6.0, 0.65 * len(groups)), 3.4 * len(profiles) * len(graphs)))
        panel = {(p, g): axes[r * len(graphs) + g][0] for r, p in enumerate(profiles) for g in range(len(graphs))}
    else:
        fig, axes = plt.subplots(len(profiles), len(graphs), figsize=(4.2 * len(graphs), 3.2 * len(profiles)),
                                 squeeze=False, sharey=True)
        panel = {(p, g): axes[r][g] for r, p in enumerate(profiles) for g in range(len(graphs))}
    for r, prof in enumerate(profiles):
        for g, graph in enumerate(graphs):
            ax = panel[(prof, g)]
            for off, label in enumerate(series):
                xs, ys, es = [], [], []
                for x, group in enumerate(groups):
                    c = next((c for c in cells if (c["profile"], c["graph"], _method_label(c), c["task"], c["dt"],
                                                   c.get("fov", 360.0), c.get("sensing_range", 0.0))
                              == (prof, graph, label) + group), None)
                    if c is not None:
                        xs.append(x + width * (off - (len(series) - 1) / 2))
                        ys.append(c["estimation_error_final"]["mean"])
                        es.append(c["estimation_error_final"]["std"] or 0.0)
                ax.bar(xs, ys, width=width, yerr=es, color=COLORS.get(label, "tab:green"), label=label)
            ax.set_xticks(range(len(groups)), [f"{t}\ndt={d:g}" if not sweep else
                                               f"{TASK_ABBR.get(t, t)}\ndt {d:g}\n{f:g}°/{r:g} m"
                                               for t, d, f, r in groups], fontsize=7)
            ax.set_title(f"{graph}, {prof}", fontsize=9)
            if g == 0 or sweep:
                ax.set_ylabel("estimation error(T) [m]")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def study(graphs, opts: dict) -> dict:
    seeds = [opts["seed"] + r for r in range(opts["runs"])]
    combos = [(prof, dt, task, fov, rs) for prof in opts["profiles"] for dt in opts["dts"] for task in opts["tasks"]
              for fov in opts["fovs"] for rs in opts["sensing_ranges"]]
    laws = opts.get("yaw_laws", [YAW_LAWS[0]])
    as_laws = opts.get("as_laws", [AS_LAWS[0]])
    prov = provenance()
    simulate_many = backends.load("centralized", runner=opts.get("runner")).simulate_many
    results = {combo: {} for combo in combos}   # the cells' order
    sensors = list(dict.fromkeys((fov, rs) for *_, fov, rs in combos))
    # one batch for the paper's sensor (the unlimited law's code path, the default study's cells exactly) and
    # one per AS heading law for every limited camera together (per-run cameras): the step's cost is mostly
    # per batch, not per run; each AS law is a batch of its own. CLF-only has one heading law and no AS law: it
    # runs with the first.
    batches = [(None, as_law, ("as", "clf") if a == 0 else ("as",), [s for s in sensors if s == UNLIMITED])
               for a, as_law in enumerate(as_laws)]
    batches += [(law, as_law, ("as", "clf") if k == 0 and a == 0 else ("as",), [s for s in sensors if s != UNLIMITED])
                for k, law in enumerate(laws) for a, as_law in enumerate(as_laws)]
    batches = [b for b in batches if b[3]]
    clf_only = set(opts.get("clf_only_tasks", []))
    plan = [(c, (law, as_law, tuple(m for m in methods if m == "clf" or c[2] not in clf_only), group))
            for c in dict.fromkeys(c[:3] for c in combos) for law, as_law, methods, group in batches]
    plan = [p for p in plan if p[1][2]]
    cells = opts["cells"]
    total = sum(len(group) * len(graphs) * len(methods) * cells[c + (YAW_LAWS[0], AS_LAWS[0])].steps
                for c, (_, _, methods, group) in plan)
    bar = cli_common.progress_bar(opts["progress"], total)
    t0 = time.perf_counter()
    try:
        for (prof, dt, task), (law, as_law, methods, group) in plan:
            params = cells[(prof, dt, task, law or YAW_LAWS[0], as_law)]
            if bar is not None:
                bar.set_description(f"{prof} dt={dt:g} {task} AS {as_law}" + ("" if law is None else
                                                                  f" {len(group)} cameras, AS {law} yaw"))
            keys = [(s, g, m) for s in group for g in graphs for m in methods]
            jobs = [(g, m, seeds, opts["cameras"][s]) for s, g, m in keys]
            progress = backends.progress_adapter(bar, len(jobs)) if bar is not None else None
            out = simulate_many(jobs, params, record_every=default_record_every(params),
                                workers=opts["workers"], progress=progress)
            for (s, g, m), res in zip(keys, out):
                key = (m, law, as_law) if m == "as" else CLF_KEY
                results[(prof, dt, task) + s].setdefault(g.name, {})[key] = res
    finally:
        if bar is not None:
            bar.close()
    prov["wall_time_s"] = round(time.perf_counter() - t0, 3)
    cells = make_cells(results, opts, {g.name: g.edges for g in graphs})
    doc = {"schema": SCHEMA, "provenance": prov,
           "config": {"graphs": [g.name for g in graphs], "runs": opts["runs"], "seeds": seeds,
                      "dts": opts["dts"], "duration": opts["duration"], "profiles": {p: PROFILES[p] for p in
                                                                                     opts["profiles"]},
                      "tasks": opts["tasks"], "rotation_rate": opts["rotation_rate"],
                      "fovs": opts["fovs"], "sensing_ranges": opts["sensing_ranges"], "yaw_laws": laws,
                      "as_laws": as_laws, "clf_only_tasks": sorted(clf_only),
                      "params": opts["base"].to_dict()},
           "cells": cells}
    table = format_table(cells)
    with Staging(opts["out"], "study.json") as stage:
        with open(stage.path("study.md"), "w", encoding="utf-8") as fh:
            fh.write(f"# Study: {opts['runs']} seeds, T = {opts['duration']:g} s, W = {opts['rotation_rate']:g} "
                     f"rad/s, wall {prov['wall_time_s']:.0f} s, commit {prov.get('git_commit')}\n\n{table}\n")
        if opts["figures"]:
            study_figure(cells, stage.path("study.png"))
        write_json(stage.path("study.json"), doc)
    print(table)
    print(f"wrote study.json, study.md{', study.png' if opts['figures'] else ''} in {opts['out']} "
          f"({prov['wall_time_s']:.0f} s)")
    return doc


def main(argv=None) -> int:
    graphs, opts = parse_args(argv)
    try:
        with cluster.connect(opts["cluster"], opts["cluster_timeout"]) as opts["runner"]:
            study(graphs, opts)
    except ParamError as exc:
        raise CliError(str(exc)) from None
    return 0
