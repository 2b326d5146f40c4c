"""Which graph events a bag keeps and what they say (rfl_msgs_tools.graph_events)."""

from __future__ import annotations

from lifecycle_msgs.msg import State, TransitionEvent
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue

from rfl_msgs_tools.graph_events import changes_of


def _event(start: tuple[int, str], goal: tuple[int, str]) -> TransitionEvent:
    msg = TransitionEvent()
    msg.start_state = State(id=start[0], label=start[1])
    msg.goal_state = State(id=goal[0], label=goal[1])
    return msg


def _parameters(node: str, changed=(), new=()) -> ParameterEvent:
    def parameter(name: str, value: float) -> Parameter:
        return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                         double_value=value))

    return ParameterEvent(node=node, changed_parameters=[parameter(*p) for p in changed],
                          new_parameters=[parameter(*p) for p in new])


def test_a_deactivate_stops_the_run_and_bring_up_is_not_kept() -> None:
    topic = "/rfl_plant/transition_event"
    (change,) = changes_of(topic, _event((3, "active"), (14, "deactivating")), 7)
    assert change.stops_run and change.line() == "/rfl_plant: active -> deactivating (deactivate)"
    assert change.bag_time_ns == 7
    (done,) = changes_of(topic, _event((14, "deactivating"), (2, "inactive")), 8)
    assert not done.stops_run and done.what == "deactivating -> inactive (deactivate)"
    assert changes_of(topic, _event((1, "unconfigured"), (10, "configuring")), 0) == []
    assert changes_of(topic, _event((13, "activating"), (3, "active")), 0) == []


def test_parameter_events_keep_changes_of_the_runs_nodes_only() -> None:
    topic = "/parameter_events"
    (change,) = changes_of(topic, _parameters("/rfl_plant", changed=[("watchdog_s", 0.04)]), 1)
    assert change.line() == "/rfl_plant: watchdog_s = 0.04" and not change.stops_run
    assert changes_of(topic, _parameters("/rfl_plant", new=[("watchdog_s", 0.0)]), 1) == []
    assert changes_of(topic, _parameters("/someone", changed=[("x", 1.0)]), 1) == []
    rig = _parameters("/rig1/rfl_plant", changed=[("alpha_limit_rad", 0.1)])
    assert [c.node for c in changes_of(topic, rig, 1, "/rig1")] == ["/rfl_plant"]
    assert changes_of(topic, rig, 1, "/rig2") == []  # another rig's
