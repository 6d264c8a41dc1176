"""`python -m bearing_as_sim.sim_node` / `ros2 run bearing_as_sim sim_node`: the simulator node (bearing_as_sim.ros.sim_node)."""
import sys

if __name__ == "__main__":  # before the heavy imports below: a stop during start-up is a clean exit 0
    from bearing_as_agent.node_lifetime import catch_stop_signals

    catch_stop_signals()

from bearing_as_sim.ros.sim_node import main  # noqa: E402 - after the stop guard, on purpose

if __name__ == "__main__":
    sys.exit(main())
