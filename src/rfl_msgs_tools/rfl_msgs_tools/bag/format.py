"""What an RFL bag holds: the topics and their message types, storage options, the typestore.

Bags are rosbag2 directories with MCAP storage, written and read with rosbags (no ROS needed).
Log times and header stamps are integer nanoseconds (docs/conventions.md, Units).
"""

from __future__ import annotations

from typing import Any

from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
)

__all__ = ["COMPRESSIONS", "RFL_TOPIC_TYPES", "stamp_ns", "typestore"]

#: The message type of every topic an RFL bag may hold.
RFL_TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    VOLTAGE_TOPIC: "std_msgs/msg/Float64",
    REFERENCE_TOPIC: "sensor_msgs/msg/JointState",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
}
#: Chunk compressions a bag may use: none, or zstd-compressed MCAP chunks.
COMPRESSIONS = ("none", "zstd")


def typestore() -> Any:
    """The rosbags typestore of the ROS 2 distribution the bags are written for."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in integer ns."""
    return int(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)
