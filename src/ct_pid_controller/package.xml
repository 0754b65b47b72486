<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ct_pid_controller</name>
  <version>0.1.0</version>
  <description>Computed-torque PID joint controller for the PUMA 560 (the on-line tracking test of Kyriakopoulos and Saridis, ICRA 1988): ROS-free core (Pinocchio model, trajectory sampling, control law) and a lockstep controller node.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>minjerk_interfaces</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>puma_description</exec_depend>
  <exec_depend>minjerk_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <exec_depend>minjerk_planner</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
