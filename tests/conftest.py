"""Test-wide set-up: every run gets its own ROS 2 domain and keeps discovery on this host."""

from __future__ import annotations

import os
import random

import pytest

# Before any rclpy import: a random domain per test run so parallel runs do not mix.
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(20, 200))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# The nodes' Fast DDS discovery profile, for the test process's own participants and the node
# processes it starts (the node mains set it too; docs/discovery.md).
from rfl_plant_sim.common.node_main import use_discovery_profile  # noqa: E402

use_discovery_profile()


@pytest.fixture
def context():
    """An rclpy context of the test's own, shut down after it."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
