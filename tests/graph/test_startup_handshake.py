"""The start-up handshake of recorder and controller (docs/discovery.md): neither takes
/rfl/joint_states (so a plant waiting for its ``min_subscribers`` cannot start) before its side
of the recorder <-> controller match on /rfl/voltage stands.
"""

from __future__ import annotations

import time

import pytest
from node_processes import START_TIMEOUT_S

pytestmark = pytest.mark.graph


def spin_until(executor, condition, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not condition():
        executor.spin_once(timeout_sec=0.02)
    return condition()


@pytest.mark.parametrize("lockstep", [False, True])
def test_recorder_waits_for_the_commands_publisher(context, tmp_path, lockstep) -> None:
    """Also in lock-step with ``use_sim_time``, before any /clock (as the launch file runs it:
    the plant publishes /clock only once the recorder took joint_states).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.common.qos import rfl_qos

    recorder = RecorderNode(context=context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "bag")),
        Parameter("wait_for_commands", value=True),
        Parameter("lockstep", value=lockstep),
        Parameter("use_sim_time", value=lockstep),
    ])
    other = rclpy.create_node("rfl_test_controller", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)

    def states_taken() -> bool:
        return "/rfl/joint_states" in recorder._subs

    try:
        assert not spin_until(executor, states_taken, 0.3)
        assert other.count_subscribers("/rfl/joint_states") == 0
        other.create_publisher(Float64, "/rfl/voltage", rfl_qos(lockstep))
        assert spin_until(executor, states_taken, START_TIMEOUT_S)
        assert spin_until(executor, lambda: other.count_subscribers("/rfl/joint_states") == 1,
                          START_TIMEOUT_S)
    finally:
        executor.shutdown()
        other.destroy_node()
        recorder.close()
        recorder.destroy_node()


def test_recorder_without_the_option_subscribes_at_once(context, tmp_path) -> None:
    from rclpy.parameter import Parameter

    from rfl_msgs_tools.bag.format import GRAPH_EVENT_TOPICS
    from rfl_msgs_tools.recorder_node import LOOP_TOPICS, RecorderNode

    recorder = RecorderNode(context=context,
                            parameter_overrides=[Parameter("output", value=str(tmp_path / "b"))])
    try:  # the loop and graph event topics at once; /diagnostics once a node publishes it
        at_once = set(LOOP_TOPICS) | set(GRAPH_EVENT_TOPICS)
        assert set(recorder._subs) == set(recorder.writer.topics) & at_once
        assert set(GRAPH_EVENT_TOPICS) <= set(recorder._subs)
    finally:
        recorder.close()
        recorder.destroy_node()


def test_controller_waits_for_its_command_subscribers(context) -> None:
    """``min_command_subscribers`` 2: joint_states only once two subscribers listen."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from rfl_inverse_controller.controller_node import ControllerNode
    from rfl_plant_sim.common.qos import rfl_qos

    controller = ControllerNode(context=context, parameter_overrides=[
        Parameter("controller", value="lqr"),
        Parameter("min_command_subscribers", value=2),
        Parameter("stats_period_s", value=0.0),
    ])
    listener = rclpy.create_node("rfl_test_listener", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)

    def states_taken() -> bool:
        return controller._state_sub is not None

    try:
        listener.create_subscription(Float64, "/rfl/voltage", lambda _m: None, rfl_qos(False))
        assert not spin_until(executor, states_taken, 0.3)
        assert listener.count_subscribers("/rfl/joint_states") == 0
        listener.create_subscription(Float64, "/rfl/voltage", lambda _m: None, rfl_qos(False))
        assert spin_until(executor, states_taken, START_TIMEOUT_S)
    finally:
        executor.shutdown()
        listener.destroy_node()
        controller.destroy_node()
