"""ROS 2 node recording topics into a rosbag2 directory with MCAP storage.

Subscriptions are ``raw=True``: the wire CDR bytes go to the bag without re-serialisation, each
message logged at its receive time on the node's clock, as rosbag2 does (with
``use_sim_time`` in lock-step, that is the simulated clock). On shutdown (SIGINT/SIGTERM through
rclpy) :meth:`close` writes the bag's footer and metadata.
"""

from __future__ import annotations

from rclpy.node import Node

from rfl_msgs_tools.bag_io import RFL_TOPIC_TYPES, BagWriter
from rfl_plant_sim.ros_common import rfl_qos, run_node

__all__ = ["RecorderNode", "main"]


def _message_class(msgtype: str) -> type:
    package, _, name = msgtype.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)  # type: ignore[no-any-return]


class RecorderNode(Node):
    """Records ``topics`` (default: every RFL topic) into ``output``."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_recorder", **kwargs)
        self.declare_parameter("output", "rfl_bag")
        self.declare_parameter("topics", list(RFL_TOPIC_TYPES))
        self.declare_parameter("compression", "none")
        self.declare_parameter("lockstep", False)
        p = self.get_parameter
        topics = [str(t) for t in p("topics").value]
        unknown = [t for t in topics if t not in RFL_TOPIC_TYPES]
        if unknown:
            raise ValueError(
                f"parameter topics: no known type for {', '.join(unknown)}; "
                f"known: {', '.join(RFL_TOPIC_TYPES)}"
            )
        self.writer = BagWriter(
            str(p("output").value),
            {t: RFL_TOPIC_TYPES[t] for t in topics},
            compression=str(p("compression").value),
        ).open()
        qos = rfl_qos(bool(p("lockstep").value))
        self._subs = [
            self.create_subscription(
                _message_class(RFL_TOPIC_TYPES[t]),
                t,
                lambda data, topic=t: self._on_message(topic, data),
                qos,
                raw=True,
            )
            for t in topics
        ]
        self.get_logger().info(f"recording {', '.join(topics)} to {self.writer.path}")

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return self.writer.counts

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.writer.is_open:
            self.writer.write(topic, self.get_clock().now().nanoseconds, data)

    def close(self) -> None:
        """Close the bag (idempotent)."""
        if self.writer.is_open:
            self.writer.close()
            self.get_logger().info(f"closed {self.writer.path}: {self.writer.counts}")


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_msgs_tools recorder_node --ros-args -p output:=BAG``."""
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
