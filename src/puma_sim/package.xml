<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>puma_sim</name>
  <version>0.1.0</version>
  <description>Simulator of any serial arm of a robot file (default the PUMA 560): a ROS-free PyBullet plant (rigid body, reflected rotor inertia, friction, torque saturation and lag, encoders) and a lockstep sim node.</description>
  <maintainer email="dev@minjerk.invalid">minjerk developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>minjerk_interfaces</exec_depend>
  <exec_depend>puma_description</exec_depend>
  <exec_depend>minjerk_common</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pybullet and pinocchio come from the workspace venv (requirements.txt) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
