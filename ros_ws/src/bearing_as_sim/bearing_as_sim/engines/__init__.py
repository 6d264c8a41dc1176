"""ROS-free engines: the batched centralized simulator, the World and the in-process distributed network."""
