"""The controller as a managed (lifecycle) node, driven by hand: inactive it takes no samples
and sends nothing; deactivated in real time it sends the safe voltage once; activated again it
starts with an empty window (no DDS traffic is needed).
"""

from __future__ import annotations

import math

import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)
SUCCESS = TransitionCallbackReturn.SUCCESS
DT_NS = 2_000_000


def _stamped(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * DT_NS, 1_000_000_000)
    return msg


def state(k: int) -> JointState:
    """Plant sample k at rest."""
    msg = _stamped(k)
    msg.position, msg.velocity, msg.effort = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    return msg


def reference(k: int, value_rad: float) -> JointState:
    """Reference sample k."""
    msg = _stamped(k)
    msg.position = [value_rad]
    return msg


@pytest.fixture
def controller(context):
    from rfl_inverse_controller.controller_node import ControllerNode

    node = ControllerNode(context=context, parameter_overrides=[
        Parameter("controller", value="lqr"), Parameter("mode", value="realtime"),
        Parameter("managed", value=True), Parameter("min_command_subscribers", value=0),
        Parameter("stats_period_s", value=0.0),
    ])
    yield node
    node.destroy_node()


def test_controller_transitions(controller) -> None:
    assert not controller.configured and controller._state_sub is None
    assert controller.trigger_configure() == SUCCESS
    sent: list[float] = []
    controller.pub.publish = lambda msg: sent.append(msg.data)  # type: ignore[method-assign]
    assert controller._state_sub is None  # inactive: no samples taken
    assert controller.set_parameters([Parameter("safe_voltage_v", value=1.5)])[0].successful
    assert controller.trigger_activate() == SUCCESS
    assert controller._state_sub is not None  # the handshake (0 subscribers) is done at once
    (refused,) = controller.set_parameters([Parameter("safe_voltage_v", value=-2.0)])
    assert not refused.successful and "may only move toward 0 V" in refused.reason  # active
    controller._on_state(state(0))
    assert sent == [1.5]  # before the first reference: the safe voltage
    for k in range(1, 20):
        controller._on_reference(reference(k, math.radians(20.0)))
        controller._on_state(state(k))
    assert controller.core.steps == 19 and sent[-1] not in (0.0, 1.5)
    assert controller.trigger_deactivate() == SUCCESS
    assert sent[-1] == 1.5 and len(sent) == 21  # the safe voltage, once
    assert controller._state_sub is None and controller.commands_sent == 20
    assert controller.trigger_activate() == SUCCESS
    assert controller.core.steps == 0 and controller._state_sub is not None  # afresh
    controller._on_state(state(5000))  # the plant ran on: a new time base, no bad message
    assert controller.bad.total == 0 and len(sent) == 22
    (refused,) = controller.set_parameters([Parameter("safe_voltage_v", value=12.0)])
    assert not refused.successful and "out of range" in refused.reason  # the descriptor
    assert controller.trigger_deactivate() == SUCCESS
    assert controller.trigger_cleanup() == SUCCESS and not controller.configured
