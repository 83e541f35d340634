<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_loop_host</name>
  <version>0.5.0</version>
  <description>The loop host (docs/architecture.md, "Two deployments of the same cores"): one node that takes the place of bridge, estimator and controller on a rig and runs their pure cores in-line on a dedicated real-time thread blocking on the rig transport; ROS is a side channel fed through a bounded drop-oldest hand-off. Also bare_loop, the same loop with no ROS at all (the benchmark's limit).</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>mmam_common</exec_depend>
  <exec_depend>mmam_bridge</exec_depend>
  <exec_depend>mmam_estimator</exec_depend>
  <exec_depend>mmam_controller</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>mmam_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
