"""Graph tests: each test gets a ROS domain of its own.

Processes of one test (and DDS participants still shutting down) must not be discovered by the
next test: a leftover subscriber would satisfy a plant's ``min_subscribers`` or a leftover
publisher would feed it commands. Child processes and rclpy contexts read ``ROS_DOMAIN_ID``
when they start, so setting it per test isolates the tests.
"""

from __future__ import annotations

import pytest

from rfl_msgs_tools.bench.ros_env import random_domain_id

_used: set[int] = set()


@pytest.fixture(autouse=True)
def own_ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh random ROS_DOMAIN_ID for this test (not used by an earlier test of the run)."""
    while True:
        domain = random_domain_id()
        if domain not in _used:
            break
    _used.add(domain)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain
