# What drone i sends its graph neighbours each round of each control step (published on
# /drone_<sender_id>/state). Receivers reject a message whose (step, round) is not newer than the last one
# accepted from that sender, from a non-neighbour, with wrong sizes or non-finite numbers.

# stamp = simulation time of the step; frame_id = "world".
std_msgs/Header header
# Id of the sending drone i, 0 .. N-1.
uint32 sender_id
# Control-step index t of this state.
uint64 step
# Tag of the message within the step, 1 .. rounds: the message sent by communication round r - 1 of step
# `step`. 0 only on the initial message (step 0, round 0) each agent sends once before the first step.
# Round r of step t consumes the neighbours' (t, r) for r > 0 and (t - 1, rounds) for r = 0
# (bearing_as_agent.distributed.protocol, consumed_tag).
uint32 round
# Sender's position estimate p_hat_i [m] (observer, eq. 8).
float64[3] p_hat
# Sender's blocks of the K iterates of the distributed eigen-iteration, [x_i^1 (3) .. x_i^K (3)]: K = 1 (the power
# iteration for v4) with the paper's AS law and CLF-only, K = as_modes with the smooth AS law (orthogonal
# iteration). Length 3K, from the run's layout (bearing_as_agent.distributed.messages.StateLayout).
float64[] x
# Sender's dynamic-average-consensus states, flattened float64; the layout (which sums, in which order) is
# StateLayout's (bearing_as_agent.distributed.messages), and the receiver checks the lengths against it.
float64[] consensus
# Sender's heading psi_i [rad] at step `step` (0 before its first measurement: the initial heading).
float64 heading
# The sender's own measurements of step `step` (empty in round 0 and with the paper's sensor), shared so that
# both ends of a link weigh it with the same pair (w_ij, w_ji): the neighbours j it senses (w_ij > 0, sorted),
# their weights and the bearings beta_ij (3 numbers per entry, flattened in seen_ids order).
uint32[] seen_ids
float64[] seen_weights
float64[] seen_bearings
