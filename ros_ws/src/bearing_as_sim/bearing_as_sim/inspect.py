"""`python -m bearing_as_sim.inspect`: look at a running system without ros2cli (bearing_as_sim.ros.inspect)."""
import sys

from bearing_as_sim.ros.inspect import main

if __name__ == "__main__":
    sys.exit(main())
