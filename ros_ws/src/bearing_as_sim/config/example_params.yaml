# Example ROS 2 parameter file for bearing-as (ROS format: `node_name: ros__parameters: {...}`).
# Usable three ways:
#   python -m bearing_as_sim.bringup --params ros_ws/src/bearing_as_sim/config/example_params.yaml
#   python -m bearing_as_sim.experiment --params ...      (the same keys, flat or ROS format)
#   ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_0 --params-file ... -p id:=0
# Keys are the Params / DistParams field names (= CLI flags with '-' -> '_'); every key is optional.
/**:
  ros__parameters:
    n: 7
    graph: cycle          # line | cycle | complete | rbr | custom (then give edges: "0-1,1-2,...")
    method: as            # as | clf
    mode: lockstep        # lockstep | realtime
    duration: 20.0        # simulated seconds
    seed: 0
    k_e: 0.1              # observer gain, eq. (8)
    rho: 0.04             # Gramian forgetting, eq. (9)
    k: 0.2                # active-sensing gain, eq. (28)
    eta: 0.01             # QP Hessian regularisation, eq. (23)
    gamma: 1.0            # CLF class-K gain
    rounds: 1             # communication rounds per control step
