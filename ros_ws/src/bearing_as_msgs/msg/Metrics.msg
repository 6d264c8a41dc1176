# Run metrics at one recorded step (published by the simulator on /sim/metrics), computed from the true
# positions and the agents' estimates; the same quantities as the offline simulators record.

# stamp = simulation time of the step; frame_id = "world".
std_msgs/Header header
# Control-step index t.
uint64 step
# Smallest non-trivial eigenvalue lambda4 of the observability Gramian of the true bearings (eq. 9),
# translations projected out.
float64 lambda4
# Next eigenvalue lambda5 (lambda4 == lambda5 within tie_tol means a tie).
float64 lambda5
# Estimation error [m] of the estimates p_hat vs the true p, translation removed (core.metrics).
float64 estimation_error
# Formation error [m] of p vs the desired formation, translation removed (core.metrics).
float64 formation_error
# Largest commanded speed max_i |u_i| [m/s] at this step.
float64 peak_speed
# Number of drones whose CBF filter was active (changed the command) at this step.
uint32 cbf_active_count
# Number of drones whose CBF problem was infeasible at this step.
uint32 cbf_infeasible_count
# Total neighbour messages rejected by all agents so far.
uint32 rejected_messages
# Number of StepDone answers that arrived late or not at all (lockstep timeouts) so far.
uint32 missed_steps
