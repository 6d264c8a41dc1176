"""bench scale --table: its K list (integers or auto), and the table's rows."""
import argparse

import pytest

from bearing_as_sim.bench import scale


def test_table_ks_takes_integers_and_auto():
    assert scale.table_ks("1,auto, 7") == [1, "auto", 7]
    for bad in ("0", "x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            scale.table_ks(bad)
    args = scale.build_parser().parse_args(["--table"])
    assert args.table and args.table_ks == [1, "auto"] and args.realtime_ns == [7, 14, 28, 40, 56]


def test_table_rows_give_every_figure_and_the_load():
    row = {"n": 40, "k": 20, "auth": True, "cpu": 0.0281, "maths": 0.011, "agent_ms_per_answer": 0.56,
           "sim_cpu": 0.35, "sim_ms_per_step": 7.0, "missed": 0.004, "holds": True, "load": 0.4}
    lines = scale.format_table([row, dict(row, cpu=None, missed=None, holds=False, auth=False)])
    assert lines[0].startswith("| N | K | auth | CPU per agent | of which maths | agent ms per answer |")
    assert lines[2] == "| 40 | 20 | on | 0.0281 | 0.0110 | 0.56 | 0.350 | 7.00 | 0.40 % | yes | 0.40 |"
    assert lines[3] == "| 40 | 20 | off | n/a | 0.0110 | 0.56 | 0.350 | 7.00 | n/a % | no | 0.40 |"
