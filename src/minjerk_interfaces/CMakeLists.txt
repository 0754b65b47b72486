cmake_minimum_required(VERSION 3.16)
project(minjerk_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/PlanMotion.srv"
  "srv/Reset.srv"
  "msg/TrackingError.msg"
  "msg/MotionSummary.msg"
  DEPENDENCIES std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
