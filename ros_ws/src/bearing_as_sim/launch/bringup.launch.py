"""ROS 2 launch file equivalent to `python -m bearing_as_sim.bringup` (for a ROS 2 install from apt, which has
`launch` / `launch_ros`; the PyPI wheels do not).

    ros2 launch bearing_as_sim bringup.launch.py n:=7 graph:=cycle method:=as mode:=lockstep \
        duration:=60 seed:=0 agents_per_process:=1 out_dir:=/tmp/bearing_as_run params_file:=<YAML>

Every argument is a bringup flag (`agents_per_process` is --agents-per-process, `out_dir` is --out,
`params_file` is --params; `auth:=true` is --auth, with `keystore:=DIR` for --keystore); an argument left empty takes the bringup's default, so the two start the same
processes with the same params.yaml (written into out_dir): the simulator and the agents, one process per
drone or K drones' nodes per process. Results (series.npz, sim_result.json) go to out_dir; the bringup's
summary.json and figure are made by the bringup only.
"""
import sys

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from bearing_as_sim.cli.bringup import launch_plan

ARGS = ("n", "graph", "edges", "method", "mode", "duration", "seed", "rate", "rounds", "agents_per_process",
        "out_dir", "params_file", "keystore")
SWITCHES = ("auth",)  # flags without a value: given when the argument is true
FLAG = {"out_dir": "--out", "params_file": "--params"}


def _processes(context):
    argv = []
    for name in ARGS:
        value = LaunchConfiguration(name).perform(context)
        if value:
            argv += [FLAG.get(name, "--" + name.replace("_", "-")), value]
    for name in SWITCHES:
        if LaunchConfiguration(name).perform(context).lower() in ("true", "1"):
            argv.append("--" + name)
    yaml_path, commands = launch_plan(argv, sys.executable)
    print(f"bearing_as: parameters in {yaml_path}")
    return [ExecuteProcess(cmd=cmd, name=name, output="screen", additional_env={"PYTHONUNBUFFERED": "1"})
            for name, cmd in commands]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(k, default_value="", description="bringup default if empty")
                              for k in ARGS + SWITCHES] + [OpaqueFunction(function=_processes)])
