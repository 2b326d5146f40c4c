"""Where the rclpy releases of the supported ROS 2 distributions differ, in one place.

The project runs on rclpy 7.1 (Jazzy) and 9.1 (Kilted) (docs/distributions.md). Both have
what the nodes use: the EventsExecutor in ``rclpy.experimental``, lifecycle nodes, the QoS
event handlers in ``rclpy.event_handler``, parameter callbacks, message-info callbacks. Some
of it only the newer one has; :data:`SINCE` names those features and the first supported
rclpy major version that has them, and :func:`has` tells whether the installed one does. Code
that needs one asks :func:`has` instead of comparing versions itself, and
tests/graph/test_rclpy_compat.py checks the table against the installed rclpy.

Only :mod:`importlib.metadata` is read here: no rclpy import, so this works before
``rclpy.init`` and without ROS 2.
"""

from __future__ import annotations

import importlib.metadata

__all__ = [
    "RCLPY_DISTROS",
    "SINCE",
    "UNKNOWN",
    "has",
    "rclpy_distro",
    "rclpy_major",
]

#: rclpy's major version -> the ROS 2 distribution that releases it (the pip wheels set no
#: ``ROS_DISTRO``): 3 Humble, 7 Jazzy, 9 Kilted.
RCLPY_DISTROS = {3: "humble", 7: "jazzy", 9: "kilted"}
#: The distribution of an rclpy that is not installed or not in :data:`RCLPY_DISTROS`.
UNKNOWN = "unknown"
#: Feature -> the first supported rclpy major version that has it.
SINCE = {
    # MessageInfo["publisher_gid"] in a subscription callback taking (msg, info): what the
    # publisher bindings tell publishers apart by (common/publisher_binding.py). rclpy 7.1's
    # info has the timestamps and sequence numbers only.
    "message_info_publisher_gid": 9,
    # ``with rclpy.init(...):`` (rclpy.init returns a context manager; 7.1 returns None)
    "init_context_manager": 9,
    # rclpy.try_shutdown(uninstall_handlers=...)
    "try_shutdown_uninstall_handlers": 9,
    # a timer callback taking a rclpy.timer.TimerInfo
    "timer_info_callbacks": 9,
    # Node.create_subscription(content_filter_options=...)
    "subscription_content_filter": 9,
}


def rclpy_major() -> int | None:
    """The installed rclpy's major version, or None without rclpy."""
    try:
        return int(importlib.metadata.version("rclpy").split(".")[0])
    except (importlib.metadata.PackageNotFoundError, ValueError):
        return None


def rclpy_distro() -> str:
    """The ROS 2 distribution of the installed rclpy (``jazzy``, ``kilted``), or
    :data:`UNKNOWN`.
    """
    major = rclpy_major()
    return UNKNOWN if major is None else RCLPY_DISTROS.get(major, UNKNOWN)


def has(feature: str) -> bool:
    """Whether the installed rclpy has ``feature`` (a key of :data:`SINCE`).

    Raises
    ------
    KeyError
        For a feature :data:`SINCE` does not name.
    """
    since = SINCE[feature]
    major = rclpy_major()
    return major is not None and major >= since
