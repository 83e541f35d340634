<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_common</name>
  <version>0.5.0</version>
  <description>Shared pieces of the MMAM graph: rig parameters (paper units to SI), unit conversions, topic names, QoS profiles, parameter declaration and the graph test harness.</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- scripts/lint.sh (pip: requirements.txt pins both) -->
  <test_depend>python3-mypy</test_depend>
  <test_depend>ruff</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
