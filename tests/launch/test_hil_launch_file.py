"""hil.launch.py's actions, built with stand-ins for launch and launch_ros (no wheels here)."""

from __future__ import annotations

from pathlib import Path

import pytest
from launch_stubs import FakeContext, load_launch_file, run_entities

LAUNCH_FILE = (Path(__file__).resolve().parents[2] / "src" / "rfl_msgs_tools" / "launch"
               / "hil.launch.py")


@pytest.fixture
def hil_launch(monkeypatch):
    return load_launch_file(LAUNCH_FILE, monkeypatch)


def _exit_handlers(actions):
    """The entities of every ``OnProcessExit`` handler among ``actions``."""
    return [action.args[0].kwargs["on_exit"] for action in actions
            if type(action).__name__ == "RegisterEventHandler"
            and type(action.args[0]).__name__ == "OnProcessExit"]


@pytest.mark.parametrize("managed", [False, True])
def test_the_nodes_exiting_one_after_another_end_the_launch_once(hil_launch, tmp_path,
                                                                 managed) -> None:
    """Each node's exit ends the launch; only the first asks for it. A second ``Shutdown``
    makes launch_ros raise "Cannot shutdown a ROS adapter that is not running" (managed).
    """
    handlers = []
    for node in hil_launch.NODES:
        actions = hil_launch._node_actions(tmp_path, node, {}, "", managed=managed)
        handlers += _exit_handlers(actions)
    assert len(handlers) == len(hil_launch.NODES) == 4
    context = FakeContext()
    events = [run_entities(entities, context) for entities in handlers]
    assert [len(e) for e in events] == [1, 0, 0, 0]
    assert type(events[0][0]).__name__ == "Shutdown"
    assert events[0][0].kwargs["reason"] == f"{list(hil_launch.NODES)[0]} exited"


def test_no_node_asks_for_an_end_once_the_launch_is_shutting_down(hil_launch, tmp_path) -> None:
    (entities,) = _exit_handlers(hil_launch._node_actions(tmp_path, "rfl_plant", {}, ""))
    context = FakeContext()
    context.is_shutdown = True  # SIGINT, or another shutdown
    assert run_entities(entities, context) == []
