<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_bag</name>
  <version>0.5.0</version>
  <description>Crash-safe rosbag2 recorder, deterministic lockstep player and checked reader for the MMAM graph.</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>mmam_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags, mcap, lz4, zstandard: PyPI only (requirements.txt / requirements-system.txt) -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>mmam_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
