"""ament_python package rfl_inverse_controller: colcon build on ROS 2, pip install -e elsewhere."""

import os

from setuptools import find_packages, setup

package_name = 'rfl_inverse_controller'


def _tree_files(folder):
    """data_files entries installing ``folder`` under share/rfl_inverse_controller/.

    One entry per subfolder.
    """
    entries = []
    for root, _dirs, files in os.walk(folder):
        paths = [os.path.join(root, f) for f in files if not f.endswith('.pyc')]
        if paths:
            entries.append((os.path.join('share', package_name, root), paths))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'tests']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *_tree_files('config'),
        *_tree_files('launch'),
        *_tree_files('models'),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='RFL-HIL developers',
    maintainer_email='rfl-hil@example.org',
    description=('ONNX neural inverse-model and baseline controllers for RFL-HIL, and their '
                 'training.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller_node = rfl_inverse_controller.controller_node:main',
        ],
    },
)
