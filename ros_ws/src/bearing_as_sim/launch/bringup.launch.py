"""ROS 2 launch file equivalent to `python -m bearing_as_sim.bringup` (for a ROS 2 install from apt, which has
`launch` / `launch_ros`; the PyPI wheels do not).

    ros2 launch bearing_as_sim bringup.launch.py n:=7 graph:=cycle method:=as mode:=lockstep \
        duration:=60 seed:=0 out_dir:=/tmp/bearing_as_run params_file:=<ROS params YAML>

It starts the simulator and one agent per drone (namespace /drone_<i>, node name `agent`) with the same
parameters the bringup would write. Results (series.npz, sim_result.json) go to out_dir; the bringup's
summary.json and figure are made by the bringup only. Neighbours come from the graph in each agent.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGS = {"n": "7", "graph": "cycle", "edges": "", "method": "as", "mode": "lockstep", "duration": "60.0",
        "seed": "0", "rate": "0.0", "rounds": "1", "out_dir": "/tmp/bearing_as_run", "params_file": ""}


def _nodes(context):
    v = {k: LaunchConfiguration(k).perform(context) for k in ARGS}
    n = int(v["n"])
    shared = {"n": n, "graph": v["graph"], "edges": v["edges"], "method": v["method"], "mode": v["mode"],
              "duration": float(v["duration"]), "seed": int(v["seed"]), "rate": float(v["rate"]),
              "rounds": int(v["rounds"])}
    files = [v["params_file"]] if v["params_file"] else []
    nodes = [Node(package="bearing_as_sim", executable="sim_node", name="sim", output="screen",
                  parameters=files + [shared, {"out_dir": v["out_dir"]}])]
    for i in range(n):
        nodes.append(Node(package="bearing_as_agent", executable="agent_node", name="agent",
                          namespace=f"drone_{i}", output="screen", parameters=files + [shared, {"id": i}]))
    return nodes


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(k, default_value=d) for k, d in ARGS.items()]
                             + [OpaqueFunction(function=_nodes)])
