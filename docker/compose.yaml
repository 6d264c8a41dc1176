# The simulator and N = 7 agents of bearing-as, one container each, on one network (the ROS 2 system of
# `make run`, split over containers). From the repository root:
#   docker compose -f docker/compose.yaml up --build --abort-on-container-exit   (results in ./results/compose/)
# The simulator exits when the run is done; --abort-on-container-exit then stops the agents too.
# Each service runs its node from the image of docker/Dockerfile (apt ROS 2 Jazzy + the colcon overlay), with
# the parameters the bringup gives (python -m bearing_as_sim.bringup): agents in namespace /drone_<i>.
#
# Why the two DDS settings below:
# - ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: LOCALHOST (the project's default everywhere else) only discovers
#   participants on the same host's loopback; each container has its own loopback, so the nodes would never
#   see each other. SUBNET discovers over the compose network (a private bridge, no traffic leaves it).
# - ipc: host: Fast DDS sees that the containers share a host and moves data through shared memory in
#   /dev/shm; with per-container IPC namespaces each container has its own /dev/shm, the SHM transport
#   fails silently and messages are lost. Sharing the host's IPC namespace makes it work (the alternative
#   is a Fast DDS XML profile with UDP only).
# ROS_DOMAIN_ID: one domain for the whole system; change it to run two systems on one host.

x-ros: &ros
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: bearing-as:jazzy
  ipc: host
  networks: [dds]
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    ROS_LOG_DIR: /tmp/ros_log
    MPLCONFIGDIR: /tmp/matplotlib

services:
  sim:
    <<: *ros
    container_name: bearing_as_sim
    volumes:
      - ../results:/ws/results
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_sim sim_node --ros-args
      -p n:=7 -p graph:=cycle -p mode:=lockstep -p out_dir:=/ws/results/compose"

  drone_0:
    <<: *ros
    container_name: bearing_as_drone_0
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_0
      -p id:=0 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_1:
    <<: *ros
    container_name: bearing_as_drone_1
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_1
      -p id:=1 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_2:
    <<: *ros
    container_name: bearing_as_drone_2
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_2
      -p id:=2 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_3:
    <<: *ros
    container_name: bearing_as_drone_3
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_3
      -p id:=3 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_4:
    <<: *ros
    container_name: bearing_as_drone_4
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_4
      -p id:=4 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_5:
    <<: *ros
    container_name: bearing_as_drone_5
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_5
      -p id:=5 -p n:=7 -p graph:=cycle -p mode:=lockstep"

  drone_6:
    <<: *ros
    container_name: bearing_as_drone_6
    command: >-
      bash -c ". /opt/ros/jazzy/setup.bash && . ros_ws/install/setup.bash &&
      exec ros2 run bearing_as_agent agent_node --ros-args -r __ns:=/drone_6
      -p id:=6 -p n:=7 -p graph:=cycle -p mode:=lockstep"

networks:
  dds:
    driver: bridge
