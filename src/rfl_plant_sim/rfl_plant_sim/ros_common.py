"""Small rclpy helpers shared by the RFL nodes (QoS, stamps, the demos' main loop)."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rfl_plant_sim.wire import QOS_DEPTH

__all__ = ["rfl_qos", "run_node", "stamp_to_ns"]


def rfl_qos(lockstep: bool) -> QoSProfile:
    """The QoS of every RFL topic: reliable, keep-last ``QOS_DEPTH``.

    In lock-step mode the topics are also transient-local, so a sample published before a
    subscriber finished discovery is still delivered and the handshake cannot stall.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE,
    )


def stamp_to_ns(stamp: object) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


#: spin_once timeout of :func:`run_node`, s: how quickly a finished node notices it is done.
SPIN_PERIOD_S = 0.1


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """The ROS 2 demos' main: init, spin, destroy, shutdown on Ctrl-C or external shutdown.

    A node with a true ``done`` attribute (a player at the end of its bag, a plant with
    ``shutdown_when_done``) ends the process, so a launch file's shutdown-on-exit fires.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        while rclpy.ok() and not getattr(node, "done", False):
            rclpy.spin_once(node, timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
