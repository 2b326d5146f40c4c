"""What the graph's own events say changed a run: parameter changes and lifecycle transitions.

ROS 2 announces every accepted parameter change of every node on ``/parameter_events``
(rcl_interfaces/ParameterEvent) and every lifecycle transition of a managed node on
``<node>/transition_event`` (lifecycle_msgs/TransitionEvent), whoever asked for it: ``ros2 param
set``, ``ros2 lifecycle set``, a launch file or ``rfl hil``. The recorder records them
(:data:`~rfl_msgs_tools.bag.format.GRAPH_EVENT_TOPICS`) and keeps one :class:`GraphChange` per
change for the run's summary.

What a bag keeps of them (:func:`changes_of`): a parameter event of one of the run's nodes
(``rfl_...`` in the run's namespace) only for the parameters it changes or deletes (a node
declaring its parameters at start changes nothing); a transition
event unless it belongs to ``configure`` or ``activate``, the transitions that bring a node up
before its run (by itself, unmanaged, or by its manager). A run without changes from outside
therefore has none of these messages, and two lock-step runs still give the same bag. During a
run the plant and the controller are active, so every transition a run can see leaves the
active state (deactivate, shutdown, an error): :attr:`GraphChange.stops_run`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rfl_msgs_tools.bag.format import PARAMETER_EVENTS_TOPIC

__all__ = ["RUN_NODE_PREFIX", "TRANSITIONS_OF_STATES", "TRANSITION_EVENT_SUFFIX", "GraphChange",
           "changes_of", "transition_name"]

#: A managed node's transition events are on ``<node>/transition_event``.
TRANSITION_EVENT_SUFFIX = "/transition_event"
#: The run's nodes are named ``rfl_...`` (``/rfl_plant``, ``/rfl_recorder`` ...): the parameter
#: events of other nodes on the domain are not the run's.
RUN_NODE_PREFIX = "/rfl_"


@dataclass(frozen=True)
class GraphChange:
    """One change the graph announced.

    Attributes
    ----------
    node
        The node changed (``/rfl_plant``; a namespace is left out, as in the bag's names).
    kind
        ``parameter`` or ``transition``.
    what
        ``watchdog_s = 0.2`` (``watchdog_s deleted``), or ``active -> deactivating
        (deactivate)``.
    bag_time_ns
        Its log time in the bag, ns (simulated time in lock-step).
    stops_run
        True for a transition out of the active state: the run cannot go on as it was.
    """

    node: str
    kind: str
    what: str
    bag_time_ns: int
    stops_run: bool = False

    def line(self) -> str:
        """``/rfl_plant: active -> deactivating (deactivate)``."""
        return f"{self.node}: {self.what}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the summary's ``changes``)."""
        return {"node": self.node, "kind": self.kind, "what": self.what,
                "bag_time_ns": self.bag_time_ns, "stops_run": self.stops_run}


def _value_text(value: Any) -> str:
    from rclpy.parameter import parameter_value_to_python

    return repr(parameter_value_to_python(value))


def _parameter_changes(msg: Any, bag_time_ns: int, namespace: str) -> list[GraphChange]:
    node = str(msg.node)
    if namespace:
        if not node.startswith(namespace + "/"):
            return []  # a node of another namespace: not this run's
        node = node[len(namespace):]
    if not node.startswith(RUN_NODE_PREFIX) or "/" in node[1:]:
        return []  # not one of the run's nodes
    out = [GraphChange(node, "parameter", f"{p.name} = {_value_text(p.value)}", bag_time_ns)
           for p in msg.changed_parameters]
    out += [GraphChange(node, "parameter", f"{p.name} deleted", bag_time_ns)
            for p in msg.deleted_parameters]
    return out


#: The transition each transition state belongs to (rcl's events name the states only).
TRANSITIONS_OF_STATES = {"configuring": "configure", "cleaningup": "cleanup",
                         "shuttingdown": "shutdown", "activating": "activate",
                         "deactivating": "deactivate", "errorprocessing": "error"}


def transition_name(start_label: str, goal_label: str) -> str:
    """The transition an event between two states belongs to: ``deactivate`` for ``active ->
    deactivating`` and for ``deactivating -> inactive``.
    """
    return TRANSITIONS_OF_STATES.get(goal_label) or TRANSITIONS_OF_STATES.get(start_label, "?")


def _transition_change(topic: str, msg: Any, bag_time_ns: int) -> GraphChange | None:
    from lifecycle_msgs.msg import State

    bring_up = {State.TRANSITION_STATE_CONFIGURING, State.TRANSITION_STATE_ACTIVATING}
    if msg.start_state.id in bring_up or msg.goal_state.id in bring_up:
        return None  # configure or activate: how a node comes up before its run
    node = topic.removesuffix(TRANSITION_EVENT_SUFFIX)
    start, goal = str(msg.start_state.label), str(msg.goal_state.label)
    label = msg.transition.label or transition_name(start, goal)
    what = f"{start} -> {goal} ({label})"
    return GraphChange(node, "transition", what, bag_time_ns,
                       stops_run=msg.start_state.id == State.PRIMARY_STATE_ACTIVE)


def changes_of(topic: str, msg: Any, bag_time_ns: int, namespace: str = "") -> list[GraphChange]:
    """The changes one graph event message announces (none: the bag does not keep it).

    Parameters
    ----------
    topic
        Its topic as the bag names it (:data:`~rfl_msgs_tools.bag.format.GRAPH_EVENT_TOPICS`).
    msg
        The deserialised message.
    bag_time_ns
        Its log time, ns.
    namespace
        The run's namespace (``/rig1``), left out of a parameter event's node name.
    """
    if topic == PARAMETER_EVENTS_TOPIC:
        return _parameter_changes(msg, bag_time_ns, namespace.rstrip("/"))
    change = _transition_change(topic, msg, bag_time_ns)
    return [] if change is None else [change]
