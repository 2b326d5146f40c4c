"""A task claims a free domain of the host that runs it; discovery stays there unless chosen."""

from __future__ import annotations

from rfl_msgs_tools.scale import task_environment, task_ros_env


def test_discovery_stays_on_the_host_unless_set() -> None:
    assert task_ros_env({}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert task_ros_env({"ROS_DOMAIN_ID": "7"}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = task_ros_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}


def test_a_task_never_inherits_a_domain_and_so_claims_one_where_it_runs() -> None:
    worker = {"ROS_DOMAIN_ID": "42", "PATH": "/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    env = task_environment(task_ros_env({}), worker)
    assert "ROS_DOMAIN_ID" not in env
    assert env["PATH"] == "/bin" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert worker["ROS_DOMAIN_ID"] == "42"  # the worker's own environment is not changed
