"""The ROS namespace of an ``rfl hil`` run: checked once, then given to every node of the run.

Every node uses relative topic names (:mod:`rfl_plant_sim.common.wire`), so a run in
``/rig1`` talks on ``/rig1/rfl/joint_states``, ``/rig1/clock`` ...; runs in different namespaces
share a ROS domain without seeing each other. Node processes get it as ``-r __ns:=NS``.
"""

from __future__ import annotations

import re

from rfl_msgs_tools.hil.errors import HilError

__all__ = ["LONGEST_NAME", "ROOT", "check_namespace", "namespace_arguments", "node_key",
           "topic_in"]

#: The root namespace: no namespace.
ROOT = ""
#: One token of a ROS 2 name: a letter or underscore, then letters, digits and underscores.
_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: The longest name a run puts under its namespace: the live view node's lifecycle service
#: (the other nodes' names and services, and the ``/rfl/...`` topics, are shorter).
LONGEST_NAME = "/rfl_live_view/get_available_transitions"


def check_namespace(namespace: str | None) -> str:
    """``namespace`` as an absolute ROS namespace (``rig1`` -> ``/rig1``); ``""`` for none.

    The namespace must pass ROS's own namespace rules (``rclpy.validate_namespace``, rmw's:
    at most 245 characters ...), and every name the run puts under it (at most
    :data:`LONGEST_NAME`) ROS's topic and service name rules (``validate_full_topic_name``: at
    most 247 characters), checked here before any node starts.

    Raises
    ------
    HilError
        A token of the namespace is not a valid ROS 2 name token, or the namespace (or a name
        under it) is refused by ROS: too long.
    """
    text = (namespace or "").strip().rstrip("/")
    if not text:
        return ROOT
    tokens = text.lstrip("/").split("/")
    for token in tokens:
        if not _TOKEN.match(token):
            raise HilError(
                f"namespace {namespace!r}: {token!r} is not a ROS name token (a letter or _, "
                "then letters, digits or _)"
            )
    absolute = "/" + "/".join(tokens)
    _check_with_ros(namespace, absolute)
    return absolute


def _check_with_ros(given: str | None, absolute: str) -> None:
    """ROS's own validation of ``absolute`` and of the longest name under it."""
    from rclpy.exceptions import (
        InvalidNamespaceException,
        InvalidServiceNameException,
        InvalidTopicNameException,
    )
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_namespace import validate_namespace

    shown = given if given is not None and len(given) <= 40 else f"{(given or '')[:37]}..."
    try:
        validate_namespace(absolute)
        validate_full_topic_name(absolute + LONGEST_NAME, is_service=True)
    except (InvalidNamespaceException, InvalidServiceNameException,
            InvalidTopicNameException) as exc:
        reason = str(exc).splitlines()[0].rstrip(":")
        raise HilError(f"namespace {shown!r} ({len(absolute)} characters) is refused by ROS: "
                       f"{reason}") from None


def namespace_arguments(namespace: str) -> list[str]:
    """The ``--ros-args`` remapping that puts a node process into ``namespace``."""
    return ["-r", f"__ns:={namespace}"] if namespace else []


def node_key(node: str) -> str:
    """The parameter-file key of ``node`` in any namespace (``/**/rfl_plant``).

    A bare ``rfl_plant`` key matches only ``/rfl_plant``, not ``/rig1/rfl_plant``.
    """
    return f"/**/{node}"


def topic_in(namespace: str, topic: str) -> str:
    """The full name of ``topic`` (``/rfl/voltage``) in ``namespace``, for messages."""
    return f"{namespace}{topic}"
