# Lockstep clock (published by the simulator on /sim/step): "the measurements of step t are out, compute".
# Sent after every drone's Bearings and Proximity of that step; agents answer with StepDone.

# stamp = simulation time of the step (t = step * dt); frame_id = "world".
std_msgs/Header header
# Control-step index t now ready (0-based).
uint64 step
# Number of drones N in the run (ids 0 .. N-1).
uint32 n
# Integration time step dt [s].
float64 dt
# True on the last message of a run: agents should finish the step, answer, then may shut down.
bool final
