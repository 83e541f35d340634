<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_ident</name>
  <version>0.5.0</version>
  <description>PRBS identification experiments and ARX/ARMAX/OE identification of the rig's unmeasured parameters (Section 4).</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>mmam_common</exec_depend>
  <exec_depend>mmam_bag</exec_depend>
  <exec_depend>mmam_plant_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>mmam_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
