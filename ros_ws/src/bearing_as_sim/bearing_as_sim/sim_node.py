"""`python -m bearing_as_sim.sim_node` / `ros2 run bearing_as_sim sim_node`: the simulator node (bearing_as_sim.ros.sim_node)."""
import sys

from bearing_as_sim.ros.sim_node import main

if __name__ == "__main__":
    sys.exit(main())
