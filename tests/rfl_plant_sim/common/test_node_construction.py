"""A node whose constructor raises is destroyed before the error leaves
(:func:`rfl_plant_sim.common.node_main.destroyed_on_error`): nothing is left for the garbage
collector to finalise later, inside the middleware.
"""

from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from rfl_plant_sim.common.node_main import destroyed_on_error
from rfl_plant_sim.plant.profile import ProfileError

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)


def _node_of(excinfo: pytest.ExceptionInfo, cls: type) -> Node:
    """The half-built ``cls`` instance from the constructor's frame of the traceback."""
    for entry in excinfo.traceback:
        node = entry.frame.f_locals.get("self")
        if isinstance(node, cls):
            return node
    raise AssertionError(f"no {cls.__name__} in the traceback")


def _destroyed(node: Node) -> bool:
    try:
        node.get_name()
    except Exception:  # rclpy's InvalidHandle: the rcl node is gone
        return True
    return False


class _Failing(Node):
    @destroyed_on_error
    def __init__(self, fail: bool, **kwargs: object) -> None:
        super().__init__("rfl_failing", **kwargs)
        self.create_timer(1.0, self._tick)  # a callback: the node is in a reference cycle
        if fail:
            raise ValueError("parameter x: bad")

    def _tick(self) -> None:
        pass


def test_a_constructor_error_destroys_the_node_and_passes_the_error_on(context) -> None:
    with pytest.raises(ValueError, match="parameter x: bad") as excinfo:
        _Failing(True, context=context)
    assert _destroyed(_node_of(excinfo, _Failing))
    node = _Failing(False, context=context)
    try:
        assert not _destroyed(node)
    finally:
        node.destroy_node()


def test_a_node_of_the_bench_that_cannot_start_is_destroyed(context) -> None:
    from rfl_plant_sim.plant_node import PlantNode

    with pytest.raises(ProfileError) as excinfo:
        PlantNode(context=context, parameter_overrides=[Parameter("profile", value="nope")])
    assert _destroyed(_node_of(excinfo, PlantNode))
