"""Launch the simulated rotary flexible link alone (plant_node as ``rfl_plant``).

    ros2 launch rfl_plant_sim plant.launch.py
    ros2 launch rfl_plant_sim plant.launch.py params_file:=/path/to/my_plant_params.yaml

``params_file`` defaults to the package's ``config/plant_params.yaml``, which holds the node's
defaults (realtime mode, the shipped paper model). The plant publishes ``/rfl/joint_states`` and
waits for commands on ``/rfl/voltage``; start a controller (or use ``hil.launch.py`` of
rfl_msgs_tools) to close the loop.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Start the plant node with its parameter file."""
    default_params = os.path.join(
        get_package_share_directory('rfl_plant_sim'), 'config', 'plant_params.yaml'
    )
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=default_params,
            description='ROS 2 parameter YAML for rfl_plant (default: the shipped defaults)',
        ),
        Node(
            package='rfl_plant_sim',
            executable='plant_node',
            name='rfl_plant',
            parameters=[LaunchConfiguration('params_file')],
            output='screen',
        ),
    ])
