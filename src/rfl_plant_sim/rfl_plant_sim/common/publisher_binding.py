"""One publisher per loop topic: bind to the first one heard, count and name the others.

A loop topic (the commands, the reference, the samples, the simulated clock) has exactly one
rightful publisher in a run. Any other process on the domain can publish on it too, and DDS
delivers its messages like the rightful ones. :class:`PublisherBinding` tells them apart by
the publisher's GID, which rclpy hands a subscription callback that takes a second argument
(``MessageInfo["publisher_gid"]``): the sole publisher the graph lists when the node binds
(:meth:`PublisherBinding.bind_sole`), else the first whose message is admitted, becomes the
topic's publisher for the rest of the run, and the messages of every other are refused and
counted. The first message of each other publisher is reported once, with its GID and, where
the graph still knows it, the node that owns it.

A publisher that goes away and comes back with a new GID (a managed node cleaned up and
configured again, a node restarted) is the same publisher: the binding follows it when the
graph no longer lists the bound GID and names the new one's node as the bound one's, and says
so once. That check runs on a refused publisher's 1st, 2nd, 4th, 8th, ... message (the graph
may list the new GID before it drops the old one), so a flood costs it a handful of graph
queries.

A message whose info carries no GID (an RMW without one) is admitted: it cannot be told
apart. docs/faults.md describes how the nodes use this.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "PublisherBinding",
    "bound_callback",
    "endpoint_nodes",
    "format_gid",
    "owner_lookup",
    "refused_summary",
]


#: Bytes of a GID that identify a publisher (what ``MessageInfo["publisher_gid"]`` holds).
GID_BYTES = 16
#: What the graph names the node of an endpoint it knows before it knows the node.
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"


def format_gid(data: bytes | bytearray | list[int]) -> str:
    """A GID as ``ros2 topic info -v`` prints it: hex bytes joined by dots."""
    return ".".join(f"{b:02x}" for b in bytes(data))


def endpoint_nodes(infos: Iterable[Any]) -> str:
    """``/ns/a, /b`` for topic endpoints (``get_publishers_info_by_topic``), sorted; a node the
    graph lists before it knows its name is "a node not named yet".
    """
    return ", ".join(sorted(
        "a node not named yet" if i.node_name == UNKNOWN_NODE_NAME
        else f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos))


def _gid_of(info: Mapping[str, Any] | None) -> bytes | None:
    try:
        data = info["publisher_gid"]["data"]  # type: ignore[index]
    except (TypeError, KeyError):  # no info, no GID
        return None
    return bytes(data)[:GID_BYTES] if data else None


class PublisherBinding:
    """The rightful publisher of one topic and the count of messages from any other.

    Parameters
    ----------
    topic
        The topic's name, for the messages.
    report
        Called once per other publisher with one line saying who was refused.
    owner_of
        Optional: the node (``/namespace/name``) that owns a GID, or None when the graph does
        not know it (a node's ``get_publishers_info_by_topic`` gives it). Without it the
        binding never follows a publisher to a new GID.
    on_rebind
        Optional: called when the binding followed its publisher to a new GID (the node may
        reset what it keeps of the stream, such as its stamps).

    Attributes
    ----------
    rebinds
        How many times the binding followed its publisher to a new GID.
    """

    def __init__(self, topic: str, report: Callable[[str], None],
                 owner_of: Callable[[bytes], str | None] | None = None,
                 on_rebind: Callable[[], None] | None = None) -> None:
        self.topic = topic
        self._report = report
        self._owner_of = owner_of
        self._on_rebind = on_rebind
        self.bound: bytes | None = None
        self._bound_raw: object = None  # the bound GID as the message info holds it
        self._bound_node: str | None = None  # the node of the bound GID, once the graph names it
        self._naming_tries = 0
        self.foreign_messages = 0
        self.rebinds = 0
        self._foreign: dict[bytes, int] = {}

    def bind_sole(self, endpoints: Sequence[Any]) -> bool:
        """Bind to the topic's publisher before any message, when the graph lists exactly one
        (``get_publishers_info_by_topic``); True when bound. With none or several the first
        message binds.
        """
        if self.bound is None and len(endpoints) == 1:
            self.bound = bytes(endpoints[0].endpoint_gid)[:GID_BYTES]
            if endpoints[0].node_name != UNKNOWN_NODE_NAME:
                self._bound_node = (f"{endpoints[0].node_namespace.rstrip('/')}/"
                                    f"{endpoints[0].node_name}")
        return self.bound is not None

    def admit(self, info: Mapping[str, Any] | None) -> bool:
        """True for a message of the bound publisher (the first admitted one binds)."""
        try:  # the common case first, at every sample: the bound publisher's GID as rclpy has it
            if info["publisher_gid"]["data"] == self._bound_raw:  # type: ignore[index]
                return True
        except (TypeError, KeyError):
            return True  # no GID: cannot be told apart
        gid = _gid_of(info)
        if gid is None:
            return True
        if self.bound is None:
            self.bound = gid
        if gid == self.bound:
            if self._name_bound_node():  # until then the next message comes here again
                self._bound_raw = info["publisher_gid"]["data"]  # type: ignore[index]
            return True
        seen = self._foreign.get(gid) or 0
        if (seen & (seen + 1)) == 0 and self._restarted_as(gid):  # the 1st, 2nd, 4th, ...
            self._follow(gid, info["publisher_gid"]["data"])  # type: ignore[index]
            return True
        self.foreign_messages += 1
        self._foreign[gid] = seen + 1
        if seen == 0:
            self._report(self.describe_foreign(gid))
        return False

    def _name_bound_node(self) -> bool:
        """Learn the bound publisher's node (for :meth:`_restarted_as`); True once known, or
        once the graph has not named it in 50 tries (no node names: no following).
        """
        if self._bound_node is None and self._owner_of is not None:
            self._bound_node = self._owner_of(self.bound or b"")
            self._naming_tries += 1
            return self._bound_node is not None or self._naming_tries >= 50
        return True

    def _restarted_as(self, gid: bytes) -> bool:
        """Whether ``gid`` is the bound publisher come back: the graph no longer lists the bound
        GID and names ``gid``'s node as the bound one's.
        """
        if self._owner_of is None or self._bound_node is None:
            return False
        return (self._owner_of(self.bound or b"") is None
                and self._owner_of(gid) == self._bound_node)

    def _follow(self, gid: bytes, raw: object) -> None:
        old, self.bound, self._bound_raw = self.bound, gid, raw
        self._foreign.pop(gid, None)
        self.rebinds += 1
        self._report(f"{self.topic}: its publisher {self._bound_node} came back with a new gid "
                     f"{format_gid(gid)} (was {format_gid(old or b'')}); following it")
        if self._on_rebind is not None:
            self._on_rebind()

    def describe_foreign(self, gid: bytes) -> str:
        """One line about a refused publisher: who it is, and who the topic is bound to."""
        return (f"{self.topic}: refusing the messages of a second publisher, {self.who(gid)}; "
                f"the topic is bound to its first publisher, gid "
                f"{format_gid(self.bound or b'')} (counted)")

    def who(self, gid: bytes) -> str:
        """``gid 01.0f... (node /ns/name)``, the node where the graph still knows it."""
        owner = self._owner_of(gid) if self._owner_of is not None else None
        return f"gid {format_gid(gid)}" + (f" (node {owner})" if owner else "")

    @property
    def first_foreign(self) -> bytes | None:
        """The GID of the first refused publisher, if any."""
        return next(iter(self._foreign), None)

    @property
    def foreign_publishers(self) -> int:
        """Distinct publishers whose messages were refused."""
        return len(self._foreign)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the bound GID, the refused messages and publishers, the rebinds."""
        return {"bound_publisher": None if self.bound is None else format_gid(self.bound),
                "foreign_messages": self.foreign_messages,
                "foreign_publishers": self.foreign_publishers,
                "rebinds": self.rebinds}


def owner_lookup(node: Any, topic: str) -> Callable[[bytes], str | None]:
    """``owner_of`` for :class:`PublisherBinding`: the node publishing ``topic`` with a GID,
    from ``node.get_publishers_info_by_topic`` (None when the graph no longer lists it).
    """

    def owner_of(gid: bytes) -> str | None:
        try:
            infos = node.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - a name for a log line is not worth a crash
            return None
        for info in infos:
            if bytes(info.endpoint_gid)[: len(gid)] == gid:
                if info.node_name == UNKNOWN_NODE_NAME:  # the endpoint is known, not its node yet
                    return None
                ns = info.node_namespace.rstrip("/")
                return f"{ns}/{info.node_name}"
        return None

    return owner_of


def bound_callback(binding: PublisherBinding, callback: Callable[..., None],
                   with_info: bool = False) -> Callable[..., None]:
    """A subscription callback taking the message info: ``callback(msg)`` (``callback(msg,
    info)`` with ``with_info``) for the messages of ``binding``'s publisher, the others refused
    and counted.

    rclpy hands such a callback ``(msg, info)``, except its EventsExecutor (rclpy 9.1), which
    hands it the one tuple ``(msg, info)``. The callback takes both: its signature says two
    arguments, which is how rclpy decides to pass the info at all.
    """

    def on_message(*args: Any) -> None:
        msg, info = args if len(args) == 2 else args[0]
        if binding.admit(info):
            if with_info:
                callback(msg, info)
            else:
                callback(msg)

    on_message.__signature__ = _MESSAGE_AND_INFO  # type: ignore[attr-defined]
    return on_message


_MESSAGE_AND_INFO = inspect.Signature([
    inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
    inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY),
])


def refused_summary(bindings: Iterable[PublisherBinding]) -> str | None:
    """``refused 3 messages of other publishers: /rfl/joint_states 3``; None for none."""
    counts = {b.topic: b.foreign_messages for b in bindings if b.foreign_messages}
    if not counts:
        return None
    total = sum(counts.values())
    parts = ", ".join(f"{topic} {n}" for topic, n in sorted(counts.items()))
    return f"refused {total} message{'s' if total != 1 else ''} of other publishers: {parts}"
