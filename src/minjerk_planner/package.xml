<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>minjerk_planner</name>
  <version>0.1.0</version>
  <description>Minimum-jerk trajectory planner for the PUMA 560 (Kyriakopoulos and Saridis, ICRA 1988): ROS-free core and a planner node.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>minjerk_interfaces</exec_depend>
  <exec_depend>minjerk_common</exec_depend>
  <exec_depend>puma_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>casadi</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>pinocchio</test_depend>
  <test_depend>ruckig</test_depend>
  <test_depend>toppra</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
