"""cli_common: --params YAML (flat and ROS format), flag override, one flag per Params field."""
from __future__ import annotations

import dataclasses

import pytest

from bearing_as_agent.core.params import ParamError, Params
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError
from bearing_as_sim.cli.experiment import build_parser


def parse(argv):
    return cli_common.parse(argv, build_parser())


def write(tmp_path, text, name="p.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_every_params_field_has_a_flag_with_help_and_default():
    parser = build_parser()
    by_dest = {a.dest: a for a in parser._actions}
    for f in dataclasses.fields(Params):
        assert f.name in by_dest, f"no flag for Params.{f.name}"
        action = by_dest[f.name]
        assert "--" + f.name.replace("_", "-") in action.option_strings
        assert action.help and "default" in action.help


def test_defaults_are_the_params_defaults():
    params, graphs, extras = parse([])
    assert params == Params()
    assert [g.name for g in graphs] == ["line", "cycle", "rbr"]
    assert extras["formation"] is None and extras["initial"] is None


def test_flags_set_params_and_graph():
    params, graphs, _ = parse(["--k-e", "0.2", "--n", "5", "--graphs", "cycle", "--no-cbf", "--u-max", "1.5"])
    assert params.k_e == 0.2 and params.n == 5 and params.cbf is False and params.u_max == 1.5
    assert len(graphs) == 1 and graphs[0].name == "cycle" and graphs[0].n == 5


def test_flat_yaml_and_flag_override(tmp_path):
    path = write(tmp_path, "k_e: 0.2\nrho: 0.05\nruns: 3\ngraphs: [line, cycle]\nduration: 10\n")
    params, graphs, extras = parse(["--params", path, "--rho", "0.06"])
    assert params.k_e == 0.2          # from the file
    assert params.rho == 0.06         # the flag wins over the file
    assert params.duration == 10.0
    assert extras["runs"] == 3
    assert [g.name for g in graphs] == ["line", "cycle"]


def test_ros_format_yaml(tmp_path):
    path = write(tmp_path, "/**:\n  ros__parameters:\n    k: 0.3\n    n: 6\n    eta: 0.02\n")
    params, graphs, _ = parse(["--params", path, "--graphs", "line"])
    assert (params.k, params.n, params.eta) == (0.3, 6, 0.02)
    assert graphs[0].n == 6


def test_ros_format_yaml_named_node_sections_merge(tmp_path):
    path = write(tmp_path, "sim:\n  ros__parameters:\n    k: 0.3\nagent:\n  ros__parameters:\n    gamma: 2.0\n")
    params, _, _ = parse(["--params", path])
    assert params.k == 0.3 and params.gamma == 2.0


def test_yaml_dashed_keys_and_edges_list(tmp_path):
    path = write(tmp_path, "k-e: 0.2\nn: 4\nedges: [[0, 1], [1, 2], [2, 3]]\n")
    params, graphs, _ = parse(["--params", path])
    assert params.k_e == 0.2
    assert graphs[0].name == "custom"
    assert graphs[0].edges.tolist() == [[0, 1], [1, 2], [2, 3]]


def test_yaml_formation_list(tmp_path):
    rows = "\n".join(f"  - [{i}, 0, 0]" for i in range(7))
    path = write(tmp_path, "formation:\n" + rows + "\n")
    _, _, extras = parse(["--params", path])
    assert extras["formation"].shape == (7, 3) and extras["formation"][3, 0] == 3.0


@pytest.mark.parametrize("text, word", [
    ("k_e: 0.1\nbogus_gain: 3\n", "bogus_gain"),          # unknown key, named
    ("k_e: [1, 2\n", "not valid YAML"),                   # YAML syntax
    ("- 1\n- 2\n", "mapping"),                            # not a mapping
    ("k_e: abc\n", "k_e"),                                # wrong type
    ("/**:\n  ros__parameters:\n    nope: 1\n", "nope"),  # unknown key in a ROS file
])
def test_bad_config_files(tmp_path, text, word):
    path = write(tmp_path, text)
    with pytest.raises((CliError, ParamError)) as info:
        parse(["--params", path])
    assert word in str(info.value) and "\n" not in str(info.value)


def test_unreadable_config_file(tmp_path):
    with pytest.raises(CliError, match="cannot read config file"):
        parse(["--params", str(tmp_path / "missing.yaml")])


def test_single_graph_parser_for_the_bringup():
    parser = cli_common.make_parser("bringup", "test", multi_graph=False, default_graphs="cycle")
    params, graphs, _ = cli_common.parse([], parser)
    assert [g.name for g in graphs] == ["cycle"]
    with pytest.raises(CliError, match="one graph"):
        cli_common.parse(["--graph", "line,cycle"], parser)


def test_formation_and_initial_inline():
    pts = ";".join(f"{i},{i % 2},0" for i in range(7))
    _, _, extras = parse(["--formation", pts, "--initial", pts])
    assert extras["formation"].shape == (7, 3) and extras["initial"][6].tolist() == [6.0, 0.0, 0.0]
