cmake_minimum_required(VERSION 3.8)
project(bearing_as_msgs)

# Only the Python type support is used by this project, but rosidl generates all default ones (C, C++,
# introspection, Fast DDS); that is what rclpy + rmw_fastrtps_cpp need at run time.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Bearings.msg"
  "msg/Proximity.msg"
  "msg/NeighborState.msg"
  "msg/SimStep.msg"
  "msg/StepDone.msg"
  "msg/Metrics.msg"
  "msg/StepBatch.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
