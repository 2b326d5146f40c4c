"""Test-wide set-up: every run gets its own ROS 2 domain and keeps discovery on this host."""

from __future__ import annotations

import os
import random

# Before any rclpy import: a random domain per test run so parallel runs do not mix.
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(20, 200))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
