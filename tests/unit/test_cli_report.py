"""The experiment's plain-text tables: column alignment and the mean ± std cells."""
from __future__ import annotations

from bearing_as_sim.cli import report


def test_columns_align_to_the_widest_cell():
    lines = report.columns(["a", "bb"], [["xxx", "y"], ["z", "wwww"]])
    assert lines == ["a    bb  ", "---  ----", "xxx  y   ", "z    wwww"]


def test_mean_std_cells():
    assert report.mean_std(None, "{:.3g}") == "-"
    assert report.mean_std({"mean": None, "std": 1.0}, "{:.3g}") == "-"
    assert report.mean_std({"mean": 1.5, "std": None}, "{:.3g}") == "1.5 ± -"
    assert report.mean_std({"mean": 1.23456, "std": 0.5}, "{:.3g}") == "1.23 ± 0.5"


def _m(v):
    return {"mean": v, "std": 0.1}


def test_results_table_rows_and_missing_columns():
    summaries = {"line": {"as": {"runs": 2, "lambda4_final": _m(0.5), "estimation_error_final": _m(1.0),
                                 "formation_error_final": _m(2.0), "peak_speed": _m(3.0)}}}
    lines = report.format_table(summaries, "title").splitlines()
    assert lines[0] == "title" and lines[1].split()[:3] == ["graph", "method", "runs"]
    row = lines[3].split("  ")
    cells = [c.strip() for c in row if c.strip()]
    assert cells[:4] == ["line", "AS", "2", "0.5 ± 0.1"]
    assert cells[-2:] == ["-", "-"]  # no CBF or tie statistic from this backend


def test_dt_table_one_row_per_step():
    m = {"runs": 1, "lambda4_final": _m(0.5), "estimation_error_final": _m(1.0),
         "formation_error_final": _m(2.0), "peak_speed": _m(3.0)}
    text = report.format_dt_table([0.02, 0.01], [{"cycle": {"clf": m}}, {"cycle": {"clf": m}}])
    rows = text.splitlines()[2:]
    assert [r.split()[:3] for r in rows] == [["cycle", "CLF-only", "0.02"], ["cycle", "CLF-only", "0.01"]]


def test_paired_table_needs_both_methods():
    assert report.format_paired({"g": {"as": {}}}) == ""
