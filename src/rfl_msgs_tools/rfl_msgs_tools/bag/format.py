"""What an RFL bag holds: the topics and their message types, storage options, the typestore.

Bags are rosbag2 directories with MCAP storage (docs/bags.md): written with mcap, read with
rosbags and mcap (no ROS needed). Log times and header stamps are integer nanoseconds
(docs/conventions.md, Units). :func:`message_definition` gives the schema of any message type
the rosbags typestore knows (every standard ROS 2 Kilted type), so a bag can hold any of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Any

from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
)

__all__ = [
    "COMPRESSIONS",
    "DIAGNOSTICS_TOPIC",
    "GRAPH_EVENT_TOPICS",
    "PARAMETER_EVENTS_TOPIC",
    "RFL_TOPIC_TYPES",
    "ROOT_TOPICS",
    "TRANSITION_EVENT_TOPICS",
    "MessageDefinition",
    "message_definition",
    "stamp_ns",
    "typestore",
]

#: The ROS diagnostics topic (diagnostic_msgs/DiagnosticArray), recorded by default.
DIAGNOSTICS_TOPIC = "/diagnostics"

#: Where ROS 2 announces every node's parameter changes (rcl_interfaces/ParameterEvent). It is
#: a root name in any namespace.
PARAMETER_EVENTS_TOPIC = "/parameter_events"
#: Where the plant's and the controller's lifecycle transitions are announced
#: (``<node>/transition_event``, lifecycle_msgs/TransitionEvent; in the node's namespace).
TRANSITION_EVENT_TOPICS = ("/rfl_plant/transition_event", "/rfl_controller/transition_event")
#: The topics on which the graph says what changed a run: parameter changes and lifecycle
#: transitions, whoever made them (:mod:`rfl_msgs_tools.graph_events` says which messages of
#: theirs a bag keeps).
GRAPH_EVENT_TOPICS: dict[str, str] = {
    PARAMETER_EVENTS_TOPIC: "rcl_interfaces/msg/ParameterEvent",
    **{topic: "lifecycle_msgs/msg/TransitionEvent" for topic in TRANSITION_EVENT_TOPICS},
}
#: Topics that keep their root name in a namespace (the recorder subscribes them as they are).
ROOT_TOPICS = frozenset({PARAMETER_EVENTS_TOPIC})

#: The message type of every topic an RFL bag may hold.
RFL_TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    VOLTAGE_TOPIC: "std_msgs/msg/Float64",
    REFERENCE_TOPIC: "sensor_msgs/msg/JointState",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    **GRAPH_EVENT_TOPICS,
}
#: Chunk compressions a bag may use: none, or zstd-compressed MCAP chunks.
COMPRESSIONS = ("none", "zstd")


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags typestore of the ROS 2 distribution the bags are written for (shared)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


@dataclass(frozen=True)
class MessageDefinition:
    """The schema of a message type as rosbag2 writes it into MCAP.

    Attributes
    ----------
    msgtype
        ``sensor_msgs/msg/JointState``.
    encoding
        MCAP schema encoding: ``ros2msg`` (or ``ros2idl``).
    text
        The concatenated definition with its dependencies (``MSG: pkg/Name`` sections).
    type_hash
        The type description hash, ``RIHS01_...`` (the same as rclpy's ``topic_type_hash``).
    """

    msgtype: str
    encoding: str
    text: str
    type_hash: str


@cache
def message_definition(msgtype: str) -> MessageDefinition:
    """The schema of ``msgtype`` from the rosbags typestore.

    Raises
    ------
    BagError
        The typestore does not know the type (not a standard ROS 2 Kilted message).
    """
    from rfl_msgs_tools.bag.errors import BagError

    store = typestore()
    if msgtype not in store.types:
        raise BagError(
            f"message type {msgtype}: no definition known (bags hold the standard ROS 2 "
            "Kilted types and the RFL topics)"
        )
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    encoding = "ros2idl" if text.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
    return MessageDefinition(msgtype, encoding, text, store.hash_rihs01(msgtype))


def stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in integer ns."""
    return int(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)
