# Proximity measurements of one drone for one control step, for collision avoidance (CBF): the relative
# positions of every other drone within r_prox (published by the simulator on /drone_<id>/proximity).

# stamp = simulation time of the step; frame_id = "world".
std_msgs/Header header
# Id of the measuring drone i, 0 .. N-1.
uint32 id
# Control-step index t this measurement belongs to.
uint64 step
# Ids j of the drones within r_prox of drone i (j != i), sorted ascending; may be empty.
uint32[] ids
# Relative positions p_j - p_i [m], 3 numbers per entry of ids (x, y, z), flattened in ids order:
# length = 3 * len(ids).
float64[] rel_positions
# Relative velocities v_j - v_i [m/s] in the world frame, same layout as rel_positions; empty when the run's
# vehicle is the integrator (its CBF uses positions only). A vehicle with dynamics (lag, rotorpy) needs them:
# its safety filter brakes on the relative velocity (bearing_as_agent.core.vehicle_cbf).
float64[] rel_velocities
