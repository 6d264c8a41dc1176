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
