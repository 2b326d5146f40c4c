"""A ROS environment of its own for a benchmark or a test: a random domain, host-local discovery.

Processes in another ROS domain cannot discover each other, so a benchmark or a test that picks
a fresh domain is not disturbed by (and does not disturb) other graphs on the same host.
"""

from __future__ import annotations

import os
import random

__all__ = ["DOMAIN_RANGE", "LOCAL_DISCOVERY", "ensure_ros_env", "random_domain_id"]

#: Domain IDs usable with Fast DDS on one host (0-232), away from the common default 0.
DOMAIN_RANGE = (20, 200)
#: Discovery limited to this host.
LOCAL_DISCOVERY = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}

_rng = random.SystemRandom()


def random_domain_id() -> int:
    """A random ROS domain ID in :data:`DOMAIN_RANGE` (inclusive)."""
    return _rng.randint(*DOMAIN_RANGE)


def ensure_ros_env() -> None:
    """Set a random domain and host-local discovery in ``os.environ`` unless already chosen."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(random_domain_id()))
    for key, value in LOCAL_DISCOVERY.items():
        os.environ.setdefault(key, value)
