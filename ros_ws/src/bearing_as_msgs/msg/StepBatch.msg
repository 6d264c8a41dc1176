# Several drones' messages of one control step in one message, between the simulator and a composed agent
# process (realtime with --agents-per-process K > 1: topics /agents/drones_<a>_to_<b>/measurements and
# /agents/drones_<a>_to_<b>/answers; docs/ros.md, "Composition"). One message per step and direction instead of
# 3K measurement messages and K answers: rclpy's and Fast DDS's cost is per message, not per byte.
# Each part is the complete serialized (CDR) message that would otherwise go out on drone ids[k]'s own
# topic -- Bearings, Proximity, nav_msgs/Odometry from the simulator, StepDone from the agents, with its
# signature trailer under --auth -- so the receiver decodes and audits each part as if it came on that topic.
uint8 BEARINGS=0
uint8 PROXIMITY=1
uint8 ODOMETRY=2
uint8 STEP_DONE=3

# stamp = simulation time of the step; frame_id = "world".
std_msgs/Header header
# Control-step index t of the parts.
uint64 step
# Part k: the drone whose topic it belongs to, its kind (constants above) and its length in bytes.
uint32[] ids
uint8[] kinds
uint32[] sizes
# The parts' bytes, concatenated in order (part k starts at sum(sizes[:k])).
uint8[] data
