<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>minjerk_common</name>
  <version>0.1.0</version>
  <description>What every minjerk node shares: names of topics/services/actions, stamps, joint-name mapping, the parameter schema loader, the node main and spin loop.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
