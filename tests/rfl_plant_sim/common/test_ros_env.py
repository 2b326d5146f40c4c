"""The bench's ROS isolation defaults, the line that states them, and their launch actions."""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import pytest

from rfl_plant_sim.common import launch_env
from rfl_plant_sim.common.ros_domain import participants_on
from rfl_plant_sim.common.ros_env import (
    isolate,
    isolated_environment,
    log_ros_environment,
    ros_environment_line,
)


@pytest.fixture
def base(tmp_path: Path) -> dict[str, str]:
    """A user environment with neither ROS variable, lock files in the test's folder."""
    return {"XDG_RUNTIME_DIR": str(tmp_path), "HOME": "/nowhere"}


def test_unset_variables_get_localhost_and_a_picked_domain(base) -> None:
    isolation = isolate(base)
    try:
        assert isolation.env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                 "ROS_DOMAIN_ID": str(isolation.domain)}
        assert 50 <= isolation.domain <= 101 and not participants_on(isolation.domain)
        assert isolation.discovery_range == "LOCALHOST"
        assert isolation.line() == (
            f"ROS domain {isolation.domain} (picked, free on this host; set ROS_DOMAIN_ID to "
            "choose), discovery range LOCALHOST (set by the launcher)")
    finally:
        isolation.release()


def test_the_users_choices_stand(base) -> None:
    user = {**base, "ROS_DOMAIN_ID": "231", "ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}
    isolation = isolate(user)
    try:
        assert isolation.env == {} and isolation.domain == 231
        assert isolation.discovery_range == "SUBNET"
        assert isolation.line() == ("ROS domain 231 (ROS_DOMAIN_ID), discovery range SUBNET "
                                    "(ROS_AUTOMATIC_DISCOVERY_RANGE)")
        second = isolate(user)  # a second launcher told the same domain: warned, not moved
        assert second.domain == 231 and second.claim.lock is None
        assert "also used by another launcher" in second.line()
    finally:
        isolation.release()


def test_a_graph_with_nodes_the_user_starts_stays_on_the_default_domain(base) -> None:
    isolation = isolate(base, pick_domain=False)
    try:
        assert isolation.domain == 0 and not isolation.claim.picked
        assert isolation.env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        assert isolation.line() == ("ROS domain 0 (ROS_DOMAIN_ID unset: the default), discovery "
                                    "range LOCALHOST (set by the launcher)")
    finally:
        isolation.release()


def test_the_environment_is_set_for_the_block_and_restored(base) -> None:
    environ = {**base, "ROS_DOMAIN_ID": ""}
    with isolated_environment(environ) as isolation:
        assert environ["ROS_DOMAIN_ID"] == str(isolation.domain)
        assert environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert isolation.claim.lock is not None and isolation.claim.lock.held
    assert environ == {**base, "ROS_DOMAIN_ID": ""}
    assert not isolation.claim.lock.held


@pytest.mark.parametrize("environ,line", [
    ({}, "ROS domain 0 (ROS_DOMAIN_ID unset), discovery range SUBNET "
         "(ROS_AUTOMATIC_DISCOVERY_RANGE unset)"),
    ({"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
     "ROS domain 42 (ROS_DOMAIN_ID), discovery range LOCALHOST (ROS_AUTOMATIC_DISCOVERY_RANGE)"),
    ({"ROS_LOCALHOST_ONLY": "1"},
     "ROS domain 0 (ROS_DOMAIN_ID unset), discovery range LOCALHOST (ROS_LOCALHOST_ONLY=1)"),
    ({"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF",
      "ROS_STATIC_PEERS": "10.0.0.2;10.0.0.3", "ROS_SECURITY_ENABLE": "true",
      "ROS_SECURITY_STRATEGY": "Enforce"},
     "ROS domain 7 (ROS_DOMAIN_ID), discovery range OFF (ROS_AUTOMATIC_DISCOVERY_RANGE), "
     "static peers 10.0.0.2;10.0.0.3, security on (Enforce)"),
])
def test_the_line_a_node_logs(environ: dict[str, str], line: str) -> None:
    domain = int(environ.get("ROS_DOMAIN_ID", "0"))
    assert ros_environment_line(domain, environ) == line


def test_a_node_logs_its_contexts_domain_once(monkeypatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "61")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    logged: list[str] = []
    node = types.SimpleNamespace(
        context=types.SimpleNamespace(get_domain_id=lambda: 61),
        get_logger=lambda: types.SimpleNamespace(info=logged.append),
    )
    log_ros_environment(node)
    assert logged == ["ROS domain 61 (ROS_DOMAIN_ID), discovery range LOCALHOST "
                      "(ROS_AUTOMATIC_DISCOVERY_RANGE)"]


def test_the_launch_files_set_the_variables_before_their_nodes(base, monkeypatch) -> None:
    actions = types.ModuleType("launch.actions")
    actions.SetEnvironmentVariable = lambda name, value: ("set", name, value)
    actions.LogInfo = lambda msg: ("log", msg)
    monkeypatch.setitem(sys.modules, "launch", types.ModuleType("launch"))
    monkeypatch.setitem(sys.modules, "launch.actions", actions)
    monkeypatch.setattr(launch_env, "_HELD", [])
    out = launch_env.isolation_actions(base)
    held = launch_env._HELD[0]
    try:
        domain = held.domain
        assert out[:3] == [("set", "ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
                           ("set", "ROS_DOMAIN_ID", str(domain)),
                           ("set", "RFL_LAUNCHER_PID", str(os.getpid()))]  # nodes end with it
        assert out[3][0] == "log" and out[3][1].endswith(
            f"; other shells join it with ROS_DOMAIN_ID={domain}")
        assert held.claim.lock.held  # kept until the launch process exits
    finally:
        held.release()
