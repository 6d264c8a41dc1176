# Bearing measurements of one drone for one control step (published by the simulator on
# /drone_<id>/bearings). One message per drone per step. The drone's own motion (its measured velocity) comes
# on /drone_<id>/odom (nav_msgs/Odometry) with the same stamp.

# stamp = simulation time of the step (t = step * dt); frame_id = "world" (bearings are in world axes).
std_msgs/Header header
# Id of the measuring drone i, 0 .. N-1.
uint32 id
# Control-step index t (0-based); the agent answers StepDone with the same step.
uint64 step
# Graph neighbours j of drone i that it senses (weight w_ij > 0), sorted ascending (the same order as the
# bearings and weights below). With the paper's sensor (fov 360, sensing_range 0) every graph neighbour.
uint32[] neighbor_ids
# Unit bearings beta_ij = (p_j - p_i) / |p_j - p_i|, 3 numbers per neighbour (x, y, z), flattened in
# neighbor_ids order: length = 3 * len(neighbor_ids). May include bearing noise if the run enables it.
float64[] bearings
# Weight w_ij in (0, 1] of each measurement (sensing model: field of view and range, core/sensing.py), in
# neighbor_ids order: length = len(neighbor_ids). 1 with the paper's sensor.
float64[] weights
# Heading psi_i [rad] of drone i (yaw about z; the camera axis is (cos psi, sin psi, 0)), in (-pi, pi].
float64 heading
