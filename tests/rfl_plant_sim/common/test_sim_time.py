"""``use_sim_time`` on the bench's nodes: fixed at start everywhere, refused by the nodes that
are the clock (:mod:`rfl_plant_sim.common.sim_time`, docs/conventions.md, Parameters).

Plain rclpy nodes in the test process check the rule itself; every node module calls it
(checked below by construction of the nodes that need no files), and
``tests/graph/test_bag_play_record.py`` sets it from outside on a playing ``player_node``.
"""

from __future__ import annotations

import pytest

from rfl_plant_sim.common.parameters import ParameterError
from rfl_plant_sim.common.sim_time import fix_use_sim_time


def _set(node, value: bool):
    from rclpy.parameter import Parameter

    (result,) = node.set_parameters([Parameter("use_sim_time", value=value)])
    return result


@pytest.mark.parametrize("owns_clock", [False, True])
def test_a_run_time_change_is_refused_with_the_reason(context, owns_clock: bool) -> None:
    import rclpy

    node = rclpy.create_node("rfl_sim_time_test", context=context)
    try:
        fix_use_sim_time(node, owns_clock=owns_clock)
        result = _set(node, True)
        assert not result.successful and "use_sim_time is read-only" in result.reason
        assert node.get_parameter("use_sim_time").value is False
        assert not node.get_clock().ros_time_is_active
    finally:
        node.destroy_node()


def test_a_clock_owner_refuses_sim_time_at_start(context) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    node = rclpy.create_node("rfl_clock_owner", context=context,
                             parameter_overrides=[Parameter("use_sim_time", value=True)])
    try:
        with pytest.raises(ParameterError, match="use_sim_time of rfl_clock_owner must be false"):
            fix_use_sim_time(node, owns_clock=True)
        fix_use_sim_time(node, owns_clock=False)  # a node that follows a clock takes it
    finally:
        node.destroy_node()


def test_the_reference_node_refuses_a_run_time_change(context) -> None:
    from rfl_reference.reference_node import ReferenceNode

    node = ReferenceNode(context=context)
    try:
        result = _set(node, True)
        assert not result.successful and "use_sim_time is read-only" in result.reason
    finally:
        node.destroy_node()
