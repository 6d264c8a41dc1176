"""ROS 2 wiring of the simulator side: the simulator node, its visuals, process management and inspect."""
