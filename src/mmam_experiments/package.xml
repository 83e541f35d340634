<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mmam_experiments</name>
  <version>0.5.0</version>
  <description>The experiments of the MMAM graph: impulse disturbance rejection (Section 6), ensembles, the multi-process graph launcher, shutdown stress, CI smoke and the reproduced documentation tables.</description>
  <maintainer email="mmam-dev@example.com">mmam developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>mmam_msgs</exec_depend>
  <exec_depend>mmam_common</exec_depend>
  <exec_depend>mmam_plant_sim</exec_depend>
  <exec_depend>mmam_estimator</exec_depend>
  <exec_depend>mmam_controller</exec_depend>
  <exec_depend>mmam_bag</exec_depend>
  <exec_depend>mmam_ident</exec_depend>
  <exec_depend>mmam_bridge</exec_depend>
  <exec_depend>mmam_loop_host</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- optuna (the Pareto search's NSGA-II and TPE samplers, studies/pareto_search.py): Debian's python3-optuna;
       the tested version is requirements.txt's pin (5.0.0; Debian 12 ships 3.1, older than the API used here) -->
  <exec_depend>python3-optuna</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the sweeps' execution layer (mmam_experiments.execution): Dask distributed and tqdm -->
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- clarabel (the rejection bound's QP solver): PyPI only (requirements.txt / requirements-system.txt) -->
  <!-- mcap-ros2-support (Foxglove's ROS 2 MCAP decoder, test_beam_bag.py): PyPI only (requirements.txt / requirements-system.txt) -->
  <test_depend>visualization_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>mmam_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
