"""Paper-style figures (matplotlib, Agg backend: no display needed).

- `experiment_figure`: the paper's Figures 2-4 for one graph, five panels left to right: (a) lambda4(t),
  (b) estimation error(t), (c) formation error(t) as mean ± std bands across runs, (d), (e) violin plots of
  the final estimation and formation errors; AS against CLF-only; with limited sensing (f) the sensing
  edges and (g) the fraction of runs whose sensing framework is rigid, over time.
- `run_figure`: one run's series (used by the ROS bringup after a single run). Its labels are plain Unicode
  text, not mathtext: the first mathtext label of a process builds matplotlib's TeX-like parser, a large part
  of the figure's time (docs/performance.md, "Scaling with N"), and the figure is drawn once per bringup.
- `dt_study_figure`: final metrics against the step, AS and CLF-only, one row per graph.
Figures are saved as small PNGs (dpi 100).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot: never needs a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = {"as": "tab:blue", "clf": "tab:orange"}
LABELS = {"as": "AS", "clf": "CLF-only"}
DPI = 100
SERIES = (("lambda4", r"$\lambda_4(t)$", "(a) information"),
          ("estimation_error", "estimation error [m]", "(b) estimation error"),
          ("formation_error", "formation error [m]", "(c) formation error"))


def _band(ax, t, runs, color, label):
    runs = np.atleast_2d(np.asarray(runs, dtype=float))
    mean = runs.mean(axis=0)
    std = runs.std(axis=0, ddof=1) if runs.shape[0] > 1 else np.zeros_like(mean)
    ax.plot(t, mean, color=color, lw=1.4, label=label)
    ax.fill_between(t, mean - std, mean + std, color=color, alpha=0.25, lw=0)


def _violins(ax, by_method: dict, key: str, ylabel: str, title: str):
    methods = [m for m in ("as", "clf") if m in by_method]
    data = [np.asarray(by_method[m][key], dtype=float).ravel() for m in methods]
    pos = np.arange(1, len(methods) + 1)
    # A violin needs spread; with a single run (or identical values) fall back to points.
    if all(d.size > 1 and np.ptp(d) > 0 for d in data):
        parts = ax.violinplot(data, positions=pos, showmeans=True, showextrema=True)
        for body, m in zip(parts["bodies"], methods):
            body.set_facecolor(COLORS[m])
            body.set_edgecolor(COLORS[m])
            body.set_alpha(0.4)
        for name in ("cmeans", "cmins", "cmaxes", "cbars"):
            if name in parts:
                parts[name].set_color("k")
                parts[name].set_linewidth(0.8)
    for p, d, m in zip(pos, data, methods):
        jitter = np.linspace(-0.06, 0.06, d.size) if d.size > 1 else np.zeros(1)
        ax.scatter(p + jitter, d, s=6, color=COLORS[m], edgecolor="none", alpha=0.8, zorder=3)
    ax.set_xticks(pos)
    ax.set_xticklabels([LABELS[m] for m in methods])
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.set_ylim(bottom=0)


# Limited sensing (the runs carry these series only then): the sensing framework over time.
SENSING_SERIES = (("sensing_edges", "sensing edges", "(f) edges seen"),
                  ("sensing_rigid", "fraction of runs IBR", "(g) sensing framework rigid"))


def experiment_figure(graph_name: str, by_method: dict, path: str) -> None:
    """by_method: {"as": result, "clf": result}, each a simulate() dict ('t' and (R, T_rec) series). With
    limited sensing two more panels: the number of sensing edges (mean ± std) and the fraction of runs whose
    sensing framework is infinitesimally bearing rigid."""
    sensing = all("sensing_edges" in r and "sensing_rigid" in r for r in by_method.values())
    ratios = [3, 3, 3, 1.6, 1.6] + ([3, 3] if sensing else [])
    fig, axes = plt.subplots(1, len(ratios), figsize=(16 + (9 if sensing else 0), 3.2),
                             gridspec_kw={"width_ratios": ratios})
    for ax, (key, ylabel, title) in zip(axes[:3], SERIES):
        for m in ("as", "clf"):
            if m in by_method:
                res = by_method[m]
                _band(ax, np.asarray(res["t"]), res[key], COLORS[m], LABELS[m])
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        if key != "lambda4":
            ax.set_ylim(bottom=0)
    axes[0].legend(fontsize=8, loc="best")
    _violins(axes[3], by_method, "estimation_error_final", "final estimation error [m]", "(d) est. error at T")
    _violins(axes[4], by_method, "formation_error_final", "final formation error [m]", "(e) form. error at T")
    if sensing:
        for ax, (key, ylabel, title) in zip(axes[5:], SENSING_SERIES):
            for m in ("as", "clf"):
                if m in by_method:
                    res = by_method[m]
                    if key == "sensing_rigid":   # a 0/1 series: the fraction of runs, no band
                        ax.plot(res["t"], np.atleast_2d(res[key]).mean(axis=0), color=COLORS[m], lw=1.4,
                                label=LABELS[m])
                    else:
                        _band(ax, np.asarray(res["t"]), res[key], COLORS[m], LABELS[m])
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylabel)
            ax.set_title(title, fontsize=9)
            ax.grid(alpha=0.3)
            ax.set_ylim(bottom=0)
        axes[6].set_ylim(-0.05, 1.05)
    runs = next(iter(by_method.values()))["lambda4_final"].shape[0]
    fig.suptitle(f"{graph_name} graph: AS vs CLF-only, {runs} runs (mean ± std)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format="png")
    plt.close(fig)


def run_figure(series: dict, path: str, title: str = "", sensing: bool = False) -> None:
    """One run: lambda4 (and lambda5 / the distributed estimate lambda4_hat if present), the errors, the
    largest speed; with `sensing` (a limited camera) and the series present, a fifth panel: the sensing edges
    over time, the steps at which that framework is not IBR shaded. `series` maps names to (T,) or (1, T)
    arrays and must hold 't'."""
    t = np.asarray(series["t"], dtype=float)

    def get(key):
        v = series.get(key)
        return None if v is None else np.asarray(v, dtype=float).reshape(-1)

    edges, rigid = get("sensing_edges"), get("sensing_rigid")
    panel = sensing and edges is not None and rigid is not None and edges.size == rigid.size == t.size
    fig, axes = plt.subplots(1, 5 if panel else 4, figsize=(17.5 if panel else 14, 3.0))
    if panel:
        ax = axes[4]
        ax.step(t, edges, where="post", lw=1.2, color="tab:green")
        ax.fill_between(t, 0, 1, where=rigid < 0.5, step="post", transform=ax.get_xaxis_transform(),
                        color="tab:red", alpha=0.15, lw=0, label="not IBR")
        ax.set_title(f"sensing edges (IBR at {100.0 * rigid.mean():.0f}% of steps)", fontsize=9)
        ax.set_ylim(bottom=0)
        if np.any(rigid < 0.5):
            ax.legend(fontsize=8)
    ax = axes[0]
    for key, label, style in (("lambda4", "λ4", "-"), ("lambda5", "λ5", ":"),
                              ("lambda4_hat", "λ4 estimate (distributed)", "--")):
        v = get(key)
        if v is not None and v.size == t.size:
            ax.plot(t, v, style, lw=1.2, label=label)
    ax.set_title("information", fontsize=9)
    ax.legend(fontsize=8)
    for ax, key, label in ((axes[1], "estimation_error", "estimation error [m]"),
                           (axes[2], "formation_error", "formation error [m]"),
                           (axes[3], "max_speed", "max_i |u_i| [m/s]")):
        v = get(key)
        if v is not None and v.size == t.size:
            ax.plot(t, v, lw=1.2)
        ax.set_title(label, fontsize=9)
        ax.set_ylim(bottom=0)
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format="png")
    plt.close(fig)


DT_METRICS = (("lambda4_final", r"$\lambda_4(T)$"), ("estimation_error_final", "est. error(T) [m]"),
              ("formation_error_final", "form. error(T) [m]"), ("peak_speed", "peak speed [m/s]"))


def dt_study_figure(study: dict, path: str) -> None:
    """study: the dt_study.json dict (results[graph][method] = list of M, one per step in study['dt'])."""
    dts = np.asarray(study["dt"], dtype=float)
    graphs = list(study["results"])
    fig, axes = plt.subplots(len(graphs), len(DT_METRICS), figsize=(13, 2.6 * len(graphs)), squeeze=False)
    for r, g in enumerate(graphs):
        for c, (key, label) in enumerate(DT_METRICS):
            ax = axes[r, c]
            for k, (m, ms) in enumerate(study["results"][g].items()):
                mean = np.array([np.nan if x[key]["mean"] is None else x[key]["mean"] for x in ms])
                std = np.array([0.0 if x[key]["std"] is None else x[key]["std"] for x in ms])
                if key == "lambda4_final":  # on a log axis show ± std as a band clipped above zero
                    std = np.minimum(std, 0.9 * mean)
                # offset the two methods slightly on the log axis so their error bars do not overlap
                ax.errorbar(dts * (1.0 + 0.04 * (k - 0.5)), mean, yerr=std, marker="o", ms=3, capsize=2,
                            color=COLORS.get(m), label=LABELS.get(m, m))
            ax.set_xscale("log")
            if key == "lambda4_final":  # lambda4(T) of AS changes by orders of magnitude with the step
                ax.set_yscale("log")
            ax.set_xticks(dts)
            ax.set_xticklabels([f"{h:g}" for h in dts], fontsize=7)
            ax.minorticks_off()
            ax.grid(alpha=0.3)
            if r == len(graphs) - 1:
                ax.set_xlabel("dt [s]")
            if c == 0:
                ax.set_ylabel(g)
            ax.set_title(label, fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("final metrics vs step (mean ± std across runs)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format="png")
    plt.close(fig)


def load_timeseries(path: str) -> dict:
    """timeseries.npz -> {graph: {method: {series: array}}} (keys GRAPH/METHOD/SERIES)."""
    out: dict = {}
    with np.load(path) as data:
        for key in data.files:
            parts = key.split("/")
            if len(parts) == 3:
                out.setdefault(parts[0], {}).setdefault(parts[1], {})[parts[2]] = data[key]
    return out


def main(argv=None) -> int:
    """`python -m bearing_as_sim.figures RESULTS_DIR --out FIG_DIR`: redraw GRAPH.png (and dt_study.png if
    RESULTS_DIR has dt_study.json) from saved results, without re-running anything."""
    import json
    import os

    from bearing_as_sim.cli.common import CliError, CliParser, run_cli

    def _main(args_in):
        p = CliParser(prog="python -m bearing_as_sim.figures", description=main.__doc__)
        p.add_argument("results", help="folder holding timeseries.npz (and/or dt_study.json)")
        p.add_argument("--out", default=None, help="folder for the PNGs (default: the results folder)")
        p.add_argument("--graphs", default=None, help="only these graphs (comma-separated)")
        args = p.parse_args(args_in)
        out = args.out or args.results
        npz = os.path.join(args.results, "timeseries.npz")
        study = os.path.join(args.results, "dt_study.json")
        if not os.path.exists(npz) and not os.path.exists(study):
            raise CliError(f"{args.results!r} holds neither timeseries.npz nor dt_study.json")
        os.makedirs(out, exist_ok=True)
        written = []
        if os.path.exists(npz):
            series = load_timeseries(npz)
            names = list(series) if args.graphs is None else [g.strip() for g in args.graphs.split(",")]
            for g in names:
                if g not in series:
                    raise CliError(f"graph {g!r} is not in {npz}")
                tmp = os.path.join(out, f".{g}.png.tmp")
                experiment_figure(g, series[g], tmp)
                os.replace(tmp, os.path.join(out, f"{g}.png"))
                written.append(f"{g}.png")
        if os.path.exists(study):
            with open(study, encoding="utf-8") as fh:
                data = json.load(fh)
            tmp = os.path.join(out, ".dt_study.png.tmp")
            dt_study_figure(data, tmp)
            os.replace(tmp, os.path.join(out, "dt_study.png"))
            written.append("dt_study.png")
        print(f"wrote {', '.join(written)} in {out}")
        return 0

    return run_cli(_main, argv)
