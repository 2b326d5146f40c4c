<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rfl_inverse_controller</name>
  <version>0.1.0</version>
  <description>Controllers for RFL-HIL: ONNX neural inverse models and the LQR and PID baselines, the controller node, the offline closed loop, linearisation and margins, and training (robust training included).</description>
  <maintainer email="rfl-hil@example.org">RFL-HIL developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>python3-setuptools</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rfl_plant_sim</exec_depend>
  <exec_depend>rfl_reference</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-protobuf</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip-backed rosdep keys -->
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <exec_depend>python-control-pip</exec_depend>
  <!-- onnx has no rosdep key: install it with pip (requirements.txt pins it) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
