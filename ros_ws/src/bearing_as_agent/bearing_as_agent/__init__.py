"""bearing_as_agent: the per-drone controller (ROS-free core + the rclpy node that wraps it)."""
