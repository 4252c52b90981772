cmake_minimum_required(VERSION 3.8)
project(comanip_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

# The msg/ files are copies of comanip's protocol/msg/comanip_msgs; comanip's tests check that they are equal
# and that this list names every one of them.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Belief.msg"
  "msg/DriverStatus.msg"
  "msg/Ergonomics.msg"
  "msg/ImpedancePlan.msg"
  "msg/ImpedanceStep.msg"
  "msg/LoopTiming.msg"
  "msg/PlannedTrajectory.msg"
  "msg/RecorderStatus.msg"
  "msg/RobotCommand.msg"
  "msg/RobotState.msg"
  "msg/SensingStatus.msg"
  "msg/SimTruth.msg"
  "msg/TareRequest.msg"
  DEPENDENCIES geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
