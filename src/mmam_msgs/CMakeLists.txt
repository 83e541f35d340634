cmake_minimum_required(VERSION 3.8)
project(mmam_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TipAcceleration.msg"
  "msg/VisionPosition.msg"
  "msg/LvdtStroke.msg"
  "msg/BaseEncoder.msg"
  "msg/ActuatorCommand.msg"
  "msg/ExternalForce.msg"
  "msg/PlantState.msg"
  "msg/EndPointEstimate.msg"
  "msg/ControllerStatus.msg"
  "msg/NodeEndpoints.msg"
  "msg/EStop.msg"
  "msg/Setpoint.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
