"""`python -m bearing_as_sim.bringup`: N agent processes and the simulator over ROS 2 (bearing_as_sim.cli.bringup)."""
import sys

from bearing_as_sim.cli.bringup import main

if __name__ == "__main__":
    sys.exit(main())
