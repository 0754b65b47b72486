cmake_minimum_required(VERSION 3.16)
project(minjerk_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/PlanMotion.srv"
  "srv/Reset.srv"
  "srv/TimeParameterize.srv"
  "srv/DesiredState.srv"
  "srv/GoalChunk.srv"
  "srv/BoundedReset.srv"
  "msg/TrackingError.msg"
  "msg/MotionSummary.msg"
  "msg/JointTolerance.msg"
  "msg/GoalEvent.msg"
  "action/ExecuteTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
