<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_bridge</name>
  <version>0.5.0</version>
  <description>Hardware bridge of the MMAM graph: the versioned binary frame protocol (docs/hardware_protocol.md), the bridge node that replaces plant, accelerometer and vision on a rig, the rig emulator (the plant core behind the protocol over UDP), the raw frame log and its replay tool.</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>mmam_common</exec_depend>
  <exec_depend>mmam_plant_sim</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>mmam_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
