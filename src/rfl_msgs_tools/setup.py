"""ament_python package rfl_msgs_tools: colcon build on ROS 2, pip install -e elsewhere."""

import os
import xml.etree.ElementTree as ET

from setuptools import find_packages, setup

package_name = 'rfl_msgs_tools'


def _tree_files(folder):
    """data_files entries installing ``folder`` under share/rfl_msgs_tools/ (one per subfolder)."""
    entries = []
    for root, _dirs, files in os.walk(folder):
        paths = [os.path.join(root, f) for f in files if not f.endswith('.pyc')]
        if paths:
            entries.append((os.path.join('share', package_name, root), paths))
    return entries


def _description():
    """The package's description, stated once: in its package.xml."""
    here = os.path.dirname(os.path.abspath(__file__))
    return ET.parse(os.path.join(here, 'package.xml')).getroot().findtext('description').strip()


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *_tree_files('config'),
        *_tree_files('launch'),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='RFL-HIL developers',
    maintainer_email='rfl-hil@example.org',
    description=_description(),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = rfl_msgs_tools.recorder_node:main',
            'player_node = rfl_msgs_tools.player_node:main',
            'live_view_node = rfl_msgs_tools.live_view_node:main',
            'rfl = rfl_msgs_tools.cli.main:main',
        ],
    },
)
