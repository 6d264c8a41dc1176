"""The bringup's parsing: which keys the user gave (flags and --params file), the control period converted
once (dt is the Euler step; --rate only another way to give it), and the launch file's plan, which is the
bringup's own parsing and processes."""
from __future__ import annotations

import pytest
import yaml

from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import bringup
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli.common import CliError


def test_parse_names_the_keys_given_on_the_command_line_and_in_the_file(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    dt: 0.02\n    graph: line\n")
    _, _, ex = cli_common.parse(["--params", str(path), "--k", "0.3", "--mode", "realtime"],
                                bringup.build_parser())
    assert {"dt", "graphs", "k", "mode"} <= ex["given"]
    assert not {"duration", "rate", "n", "params"} & ex["given"]


@pytest.mark.parametrize("argv, dt", [
    ([], Params().dt),                                    # lockstep: Params' step
    (["--mode", "realtime"], 1.0 / bringup.DEFAULT_REALTIME_RATE),
    (["--mode", "realtime", "--dt", "0.04"], 0.04),       # a dt given is the control period in either mode
    (["--rate", "25"], 0.04),
    (["--rate", "25", "--dt", "0.04"], 0.04),
])
def test_the_control_period_is_dt_converted_from_rate_once(argv, dt, tmp_path):
    params, _, _, opts = bringup.parse_args([*argv, "--out", str(tmp_path)])
    assert params.dt == dt and params.duration == bringup.DEFAULT_DURATION
    assert "rate" not in opts


def test_a_dt_or_duration_in_the_params_file_counts_as_given(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("dt: 0.04\nduration: 8.0\nmode: realtime\n")
    params, _, _, _ = bringup.parse_args(["--params", str(path), "--out", str(tmp_path)])
    assert params.dt == 0.04 and params.duration == 8.0
    with pytest.raises(CliError, match="disagree"):
        bringup.parse_args(["--params", str(path), "--rate", "50", "--out", str(tmp_path)])


@pytest.mark.parametrize("rate", ["0", "-5", "nan"])
def test_a_bad_rate_is_one_line(rate, tmp_path):
    with pytest.raises(CliError, match="--rate must be a positive number"):
        bringup.parse_args(["--rate", rate, "--out", str(tmp_path)])


def test_the_launch_plan_is_the_bringups_processes_and_parameter_file(tmp_path):
    path, commands = bringup.launch_plan(["--n", "5", "--agents-per-process", "2", "--mode", "realtime",
                                          "--out", str(tmp_path)], "python3")
    assert [name for name, _ in commands] == ["sim", "drones_0-1", "drones_2-3", "drone_4"]
    assert commands[1][1][:5] == ["python3", "-m", "bearing_as_agent.agent_group", "--ids", "0,1"]
    shared = yaml.safe_load(open(path))["/**"]["ros__parameters"]
    # one parameter for the control period, the bringup's defaults (duration, realtime rate)
    assert "rate" not in shared and shared["dt"] == 1.0 / bringup.DEFAULT_REALTIME_RATE
    assert shared["duration"] == bringup.DEFAULT_DURATION and shared["n"] == 5 and shared["mode"] == "realtime"
    with pytest.raises(CliError, match="record"):
        bringup.launch_plan(["--record", "--out", str(tmp_path / "r")], "python3")


def test_the_launch_file_maps_its_arguments_to_bringup_flags(tmp_path, monkeypatch):
    """The launch file with stand-ins for `launch` (apt only): its arguments become bringup flags, the empty
    ones are left to the bringup's defaults, and it starts what launch_plan returns."""
    import importlib.util
    import sys
    import types
    from pathlib import Path

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    values = {"n": "4", "agents_per_process": "2", "out_dir": str(tmp_path), "mode": "", "auth": "true"}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return values.get(self.name, "")

    stubs = {"launch": types.ModuleType("launch"), "launch.actions": types.ModuleType("launch.actions"),
             "launch.substitutions": types.ModuleType("launch.substitutions")}
    stubs["launch"].LaunchDescription = Recorded
    for name in ("DeclareLaunchArgument", "ExecuteProcess", "OpaqueFunction"):
        setattr(stubs["launch.actions"], name, type(name, (Recorded,), {}))
    stubs["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    for name, mod in stubs.items():
        monkeypatch.setitem(sys.modules, name, mod)
    path = Path(__file__).resolve().parents[2] / "ros_ws/src/bearing_as_sim/launch/bringup.launch.py"
    spec = importlib.util.spec_from_file_location("bringup_launch_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    declared = [a.args[0] for a in mod.generate_launch_description().args[0] if type(a).__name__ != "OpaqueFunction"]
    assert "agents_per_process" in declared and "out_dir" in declared
    processes = mod._processes(None)
    assert [p.kwargs["name"] for p in processes] == ["sim", "drones_0-1", "drones_2-3"]
    shared = yaml.safe_load((tmp_path / "params.yaml").read_text())["/**"]["ros__parameters"]
    assert shared["n"] == 4 and shared["mode"] == "lockstep" and shared["dt"] == Params().dt
    assert shared["auth"] is True and shared["auth_keystore"] == str(tmp_path / "keys")   # auth:=true is --auth
