"""A ROS domain of its own per task, and discovery kept on the host unless the caller chose."""

from __future__ import annotations

import pytest

from rfl_msgs_tools.scale import ROS_DOMAIN_ID_MAX, ScaleError, task_domain_id, task_ros_env
from rfl_msgs_tools.scale.ros_env import base_domain_id


def test_tasks_get_distinct_domains_that_wrap_in_the_valid_range() -> None:
    domains = [task_domain_id(200, i) for i in range(ROS_DOMAIN_ID_MAX + 1)]
    assert domains[:3] == [200, 201, 202]
    assert domains[33] == 0  # 200 + 33 = 233 wraps to 0
    assert sorted(domains) == list(range(ROS_DOMAIN_ID_MAX + 1))


def test_discovery_stays_on_the_host_unless_set() -> None:
    assert task_ros_env(42, 1, {}) == {"ROS_DOMAIN_ID": "43",
                                       "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = task_ros_env(42, 0, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_the_base_domain_is_the_callers_or_random() -> None:
    assert base_domain_id({"ROS_DOMAIN_ID": "7"}) == 7
    assert 0 <= base_domain_id({}) <= ROS_DOMAIN_ID_MAX


@pytest.mark.parametrize(("call", "message"), [
    (lambda: base_domain_id({"ROS_DOMAIN_ID": "x"}), "ROS_DOMAIN_ID must be an integer 0-232"),
    (lambda: base_domain_id({"ROS_DOMAIN_ID": "300"}), "ROS_DOMAIN_ID must be a ROS domain ID"),
    (lambda: task_domain_id(-1, 0), "the base domain must be a ROS domain ID 0-232, got -1"),
    (lambda: task_domain_id(0, -1), "a task index must be 0 or more, got -1"),
])
def test_bad_domains_are_one_line_errors(call, message: str) -> None:
    with pytest.raises(ScaleError, match=message):
        call()
