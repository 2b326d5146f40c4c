# The rosdep keys the packages' package.xml files depend on (and tests/test_architecture.py
# maps imports to), as each supported distribution resolves them on its platform, Ubuntu 24.04
# (noble): a ROS package of the distribution, an apt package or a pip package. Taken from
# ros/rosdistro at commit 8468e88ccd523427f9131e39d2af0938f1c298b2 (2026-08-22):
# <distro>/distribution.yaml, rosdep/base.yaml and rosdep/python.yaml. A new key must be
# looked up there for every distribution and added here (tests/test_rosdep_keys.py).
distributions:
  jazzy:
    ament_index_python: ros package
    builtin_interfaces: ros package
    diagnostic_msgs: ros package
    launch: ros package
    launch_ros: ros package
    lifecycle_msgs: ros package
    mcap-ros2-support: pip mcap-ros2-support
    python-control-pip: pip control
    python3-matplotlib: apt python3-matplotlib
    python3-numpy: apt python3-numpy
    python3-onnxruntime-pip: pip onnxruntime
    python3-protobuf: apt python3-protobuf
    python3-pytest: apt python3-pytest
    python3-rosbags-pip: pip rosbags
    python3-scipy: apt python3-scipy
    python3-setuptools: apt python3-setuptools
    python3-torch: apt python3-torch
    python3-tqdm: apt python3-tqdm
    python3-yaml: apt python3-yaml
    rcl_interfaces: ros package
    rclpy: ros package
    rosgraph_msgs: ros package
    sensor_msgs: ros package
    std_msgs: ros package
  kilted:
    ament_index_python: ros package
    builtin_interfaces: ros package
    diagnostic_msgs: ros package
    launch: ros package
    launch_ros: ros package
    lifecycle_msgs: ros package
    mcap-ros2-support: pip mcap-ros2-support
    python-control-pip: pip control
    python3-matplotlib: apt python3-matplotlib
    python3-numpy: apt python3-numpy
    python3-onnxruntime-pip: pip onnxruntime
    python3-protobuf: apt python3-protobuf
    python3-pytest: apt python3-pytest
    python3-rosbags-pip: pip rosbags
    python3-scipy: apt python3-scipy
    python3-setuptools: apt python3-setuptools
    python3-torch: apt python3-torch
    python3-tqdm: apt python3-tqdm
    python3-yaml: apt python3-yaml
    rcl_interfaces: ros package
    rclpy: ros package
    rosgraph_msgs: ros package
    sensor_msgs: ros package
    std_msgs: ros package
platform: ubuntu noble
