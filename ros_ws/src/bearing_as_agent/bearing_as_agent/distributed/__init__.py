"""The per-drone (distributed) algorithm, ROS-free: what one drone runs with its own measurements and its
neighbours' messages. Modules: agent (one drone's controller), config (the estimator gains), consensus
(dynamic average consensus), fastmath (plain-float forms of the core's per-drone formulas), messages (what
drones exchange and receive), power_iteration (v4, lambda4), protocol (the round protocol: which message a
round consumes, when a round runs), sensing_links (a drone's links under the sensing model: both ends of a
link use the same pair of weights).
"""
