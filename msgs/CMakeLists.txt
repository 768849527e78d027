cmake_minimum_required(VERSION 3.8)
project(uav_collision_msgs)

find_package(ament_cmake REQUIRED)
find_package(std_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CollisionEvent.msg"
  "msg/SafetyVeto.msg"
  "msg/LearnerStatus.msg"
  "msg/SafetyFilterState.msg"
  "srv/Reset.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
