# An agent's answer to step t (published by the agent on /drone_<id>/step_done): its velocity command
# for step t and its estimate after it. The simulator integrates p += dt * u once it has StepDone of step t
# from every drone (lockstep), or at its next tick with the latest answers (realtime).
# Before the first step the agent sends status READY (repeatedly, until the first measurements arrive) once
# all of its links are matched; the simulator starts when every drone is READY.
uint8 READY=0
uint8 DONE=1

# stamp = simulation time of the step being answered; frame_id = "world".
std_msgs/Header header
# Id of the answering drone i, 0 .. N-1.
uint32 id
# Control-step index t answered (equals Bearings.step of the measurements used).
uint64 step
# READY or DONE (constants above).
uint8 status
# Velocity command u_i [m/s] in world axes (x, y, z), after the CBF safety filter.
float64[3] velocity
# The agent's position estimate p_hat_i [m] after this step (for the ground-truth metrics and RViz).
float64[3] p_hat
# The agent's own estimate of lambda4 (distributed power iteration); NaN if it has none.
float64 lambda4_hat
# Number of neighbour messages the agent rejected so far (stale, wrong sender, wrong size, non-finite).
uint32 rejected_messages
# The agent's heading-rate command omega_i [rad/s] for step t (the simulator integrates psi += dt omega).
float64 omega
# Number of steps so far at which the agent had no odometry (it assumed it flew its command).
uint32 odometry_missing
