# control_msgs, only what FollowJointTrajectory needs: built here because no control_msgs
# wheel exists for this workspace's pip-installed ROS. A ROS install that has control_msgs
# keeps its own: scripts/env.sh then makes colcon skip this package (COLCON_IGNORE), and a
# plain `colcon build` without it installs nothing from here (the check below).
cmake_minimum_required(VERSION 3.16)
project(control_msgs)

# The first prefix after our own install that ament_index would find it in wins.
string(REPLACE ":" ";" _mj_prefixes "$ENV{AMENT_PREFIX_PATH}")
foreach(_mj_prefix IN LISTS _mj_prefixes)
  get_filename_component(_mj_real "${_mj_prefix}" REALPATH)
  get_filename_component(_mj_ours "${CMAKE_INSTALL_PREFIX}" REALPATH)
  if(NOT _mj_real STREQUAL _mj_ours AND
     EXISTS "${_mj_prefix}/share/ament_index/resource_index/packages/control_msgs")
    message(STATUS "control_msgs is installed in ${_mj_prefix}: that one is used, nothing is built here")
    return()
  endif()
endforeach()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/JointTolerance.msg"
  "msg/JointComponentTolerance.msg"
  "action/FollowJointTrajectory.action"
  DEPENDENCIES action_msgs builtin_interfaces std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
