<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rfl_msgs_tools</name>
  <version>0.1.0</version>
  <description>The RFL-HIL bench around the nodes: bags (record, replay, verify, repair), HIL runs and campaigns, analyses over bags (identification, BIBO, certificates, robustness sweeps and Monte-Carlo), commissioning, the live view, reports, benchmarks and the rfl command.</description>
  <maintainer email="rfl-hil@example.org">RFL-HIL developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>python3-setuptools</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rfl_plant_sim</exec_depend>
  <exec_depend>rfl_reference</exec_depend>
  <exec_depend>rfl_inverse_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip-backed rosdep key -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- mcap has no rosdep key: install it with pip (requirements.txt pins it) -->
  <!-- dask and distributed (the scale-out of rfl campaign) have no rosdep key either: install
       them with pip (requirements.txt pins them; docs/scale_out.md) -->
  <!-- foxglove-sdk (the live view, docs/live_view.md) has no rosdep key: install it with pip
       (requirements.txt pins it) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
