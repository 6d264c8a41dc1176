"""The experiment's plain-text tables: results (mean ± std per graph and method), AS against CLF-only paired
by seed, and the step study."""
from __future__ import annotations

import numpy as np

METHOD_LABEL = {"as": "AS", "clf": "CLF-only"}
# (summary key, column title, number format) of the results table; the step-study table has the first four
RESULT_COLUMNS = [("lambda4_final", "lambda4(T)", "{:.4g}"), ("estimation_error_final", "est. err(T) [m]", "{:.3g}"),
                  ("formation_error_final", "form. err(T) [m]", "{:.3g}"), ("peak_speed", "peak |u| [m/s]", "{:.3g}"),
                  ("cbf_active_fraction", "CBF active", "{:.3f}"), ("tie_fraction", "tied", "{:.3f}")]
DT_COLUMNS = [("lambda4_final", "lambda4(T)", "{:.4g}"), ("estimation_error_final", "est. err(T)", "{:.3g}"),
              ("formation_error_final", "form. err(T)", "{:.3g}"), ("peak_speed", "peak |u|", "{:.3g}")]


def columns(header: list[str], rows: list[list[str]]) -> list[str]:
    """Header, dashes and rows, each column left-aligned to its widest cell, two spaces between columns."""
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]

    def line(r):
        return "  ".join(c.ljust(w) for c, w in zip(r, widths))

    return [line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]


def mean_std(s: dict | None, fmt: str) -> str:
    """`mean ± std` of one {"mean", "std"} entry; "-" for a missing entry or mean, "-" for a null std."""
    if s is None or s["mean"] is None:
        return "-"
    sd = "-" if s["std"] is None else fmt.format(s["std"])
    return f"{fmt.format(s['mean'])} ± {sd}"


def format_table(summaries: dict, title: str = "") -> str:
    """Plain-text results table: one row per (graph, method), mean ± std across runs."""
    header = ["graph", "method", "runs"] + [c[1] for c in RESULT_COLUMNS]
    rows = []
    for graph, by_method in summaries.items():
        for method, m in by_method.items():
            rows.append([graph, METHOD_LABEL.get(method, method), str(m["runs"])]
                        + [mean_std(m.get(key), fmt) for key, _, fmt in RESULT_COLUMNS])
    return "\n".join(([title] if title else []) + columns(header, rows))


def format_paired(results: dict) -> str:
    """AS against CLF-only run by run (same seeds): ratio of mean final lambda4, mean paired difference of
    the final errors (AS - CLF-only, ± its standard error) and in how many runs AS has the lower error."""
    header = ["graph", "lambda4(T) AS/CLF", "est. err AS-CLF [m]", "AS lower est.", "form. err AS-CLF [m]",
              "AS lower form."]
    rows = []
    for graph, by in results.items():
        if not {"as", "clf"} <= set(by):
            continue
        a, c = by["as"], by["clf"]
        row = [graph]
        lam_c = float(np.mean(c["lambda4_final"]))
        row.append(f"{float(np.mean(a['lambda4_final'])) / lam_c:.3g}" if lam_c > 0 else "-")
        for key in ("estimation_error_final", "formation_error_final"):
            d = np.asarray(a[key], float) - np.asarray(c[key], float)
            se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else float("nan")
            row.append(f"{d.mean():+.3f} ± {se:.3f}")
            row.append(f"{int(np.sum(d < 0))}/{d.size}")
        rows.append(row)
    if not rows:
        return ""
    return "\n".join(["AS vs CLF-only, paired by seed (difference ± standard error)"] + columns(header, rows))


def format_dt_table(dts, by_dt: list[dict]) -> str:
    """dt-study table: for each graph and method, the final metrics (mean ± std) at each step."""
    header = ["graph", "method", "dt"] + [c[1] for c in DT_COLUMNS]
    rows = []
    for graph in by_dt[0]:
        for method in by_dt[0][graph]:
            for h, summ in zip(dts, by_dt):
                m = summ[graph][method]
                rows.append([graph, METHOD_LABEL.get(method, method), f"{h:g}"]
                            + [mean_std(m[key], fmt) for key, _, fmt in DT_COLUMNS])
    return "\n".join(columns(header, rows))
