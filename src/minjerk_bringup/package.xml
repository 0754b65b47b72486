<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>minjerk_bringup</name>
  <version>0.1.0</version>
  <description>The minjerk command line: offline planning, service calls, launch-less bringup, live errors, and the paper's experiment.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>minjerk_interfaces</exec_depend>
  <exec_depend>minjerk_planner</exec_depend>
  <exec_depend>puma_description</exec_depend>
  <exec_depend>puma_sim</exec_depend>
  <exec_depend>ct_pid_controller</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
