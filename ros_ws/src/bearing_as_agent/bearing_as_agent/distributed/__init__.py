"""The per-drone (distributed) algorithm, ROS-free: what one drone runs with its own measurements and its
neighbours' messages. Modules: consensus (dynamic average consensus), power_iteration (v4, lambda4),
messages (what drones exchange and receive), config (the estimator gains), agent (one drone's controller).
"""
