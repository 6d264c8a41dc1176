"""ROS-free mathematics of bearing-based active sensing (numpy/scipy only; importing it never imports rclpy)."""
