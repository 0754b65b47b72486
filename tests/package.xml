<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>minjerk_integration_tests</name>
  <version>0.1.0</version>
  <description>Launch-less integration tests of the minjerk suite: nodes as real processes on an isolated ROS domain.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <test_depend>rclpy</test_depend>
  <test_depend>minjerk_interfaces</test_depend>
  <test_depend>control_msgs</test_depend>
  <test_depend>minjerk_planner</test_depend>
  <test_depend>puma_sim</test_depend>
  <test_depend>ct_pid_controller</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
