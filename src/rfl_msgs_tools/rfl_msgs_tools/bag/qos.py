"""Offered QoS profiles as rosbag2 records them (metadata version 9), without ROS.

rosbag2 stores, per topic, the QoS every publisher of the topic offered, as a list of profiles:
in ``metadata.yaml`` (``topics_with_message_count[].topic_metadata.offered_qos_profiles``, a YAML
list) and in the MCAP channel's metadata (key ``offered_qos_profiles``, the same list as a YAML
string). A profile here is that list's element, a dict::

    {"history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
     "deadline": {"sec": 9223372036, "nsec": 854775807}, "lifespan": {...},
     "liveliness": "automatic", "liveliness_lease_duration": {...},
     "avoid_ros_namespace_conventions": False}

Durations are ``rmw_time_t`` (``sec``, ``nsec``); ``9223372036 s 854775807 ns`` is "infinite".
Policies are the rmw names (``keep_last``, ``best_effort``, ``transient_local`` ...).
:func:`profile_from_endpoint` converts an rclpy ``QoSProfile`` (from
``Node.get_publishers_info_by_topic``) by its attributes, so this module needs no rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

from rfl_msgs_tools.bag.errors import BagError
from rfl_plant_sim.common.wire import NS_PER_S

__all__ = [
    "QosProfile",
    "adapt_offer_to_recorded",
    "adapt_request_to_offers",
    "dump_profiles",
    "load_profiles",
    "profile_from_endpoint",
    "profile_from_rosbags",
]

#: One offered QoS profile in rosbag2's version-9 form (see the module docstring).
QosProfile = dict[str, Any]

#: The duration rmw reports for an unset deadline, lifespan or lease (RMW_DURATION_INFINITE), ns.
INFINITE_NS = 2**63 - 1
#: The policies that decide whether a publisher and a subscription match (rosbag2 compares these).
COMPATIBILITY_KEYS = ("reliability", "durability", "deadline", "liveliness",
                      "liveliness_lease_duration")


def _duration(value: Any) -> dict[str, int]:
    """``rmw_time_t`` of an rclpy Duration (``nanoseconds``) or an int of ns."""
    ns = int(getattr(value, "nanoseconds", value))
    sec, nsec = divmod(max(ns, 0), NS_PER_S)
    return {"sec": int(sec), "nsec": int(nsec)}


def _policy(value: Any) -> str:
    """The rmw name of an rclpy policy enum (``ReliabilityPolicy.BEST_EFFORT`` -> best_effort)."""
    return str(getattr(value, "name", value)).lower()


def profile_from_endpoint(qos: Any) -> QosProfile:
    """One offered profile from an rclpy ``QoSProfile`` (a publisher's, as discovered).

    Parameters
    ----------
    qos
        Anything with rclpy's QoSProfile attributes: ``history``, ``depth``, ``reliability``,
        ``durability``, ``deadline``, ``lifespan``, ``liveliness``,
        ``liveliness_lease_duration`` (Durations, ns) and ``avoid_ros_namespace_conventions``.

    Returns
    -------
    dict
        The profile as rosbag2 writes it (metadata version 9).
    """
    return {
        "history": _policy(qos.history),
        "depth": int(qos.depth),
        "reliability": _policy(qos.reliability),
        "durability": _policy(qos.durability),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": _policy(qos.liveliness),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def dump_profiles(profiles: Sequence[QosProfile]) -> str:
    """The YAML string of an MCAP channel's ``offered_qos_profiles`` (``[]`` for none)."""
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False).strip()


def load_profiles(text: str | Sequence[QosProfile] | None) -> list[QosProfile]:
    """Profiles from a channel's YAML string or a metadata.yaml list (empty for none).

    Raises
    ------
    BagError
        The text is not a YAML list of mappings.
    """
    if not text:
        return []
    items = yaml.safe_load(text) if isinstance(text, str) else list(text)
    if not isinstance(items, list) or not all(isinstance(p, dict) for p in items):
        raise BagError(f"offered_qos_profiles is not a list of profiles: {str(text)[:60]!r}")
    return [dict(p) for p in items]


def adapt_request_to_offers(profiles: Sequence[QosProfile]) -> dict[str, str]:
    """Reliability and durability a subscription should ask for to match every offer.

    rosbag2's recorder rule (``Rosbag2QoS::adapt_request_to_offers``): reliable only when every
    publisher offers reliable, transient-local only when every publisher offers it; else the
    weaker policy, which matches all of them.
    """
    every = bool(profiles)
    return {
        "reliability": "reliable" if every and all(
            p.get("reliability") == "reliable" for p in profiles) else "best_effort",
        "durability": "transient_local" if every and all(
            p.get("durability") == "transient_local" for p in profiles) else "volatile",
    }


def adapt_offer_to_recorded(profiles: Sequence[QosProfile]) -> QosProfile | None:
    """The profile a player should offer: the recorded one when every recorded publisher offered
    the same compatibility policies, else None (use the default).

    rosbag2's player rule (``Rosbag2QoS::adapt_offer_to_recorded_offers``); history and
    lifespan do not count, and the player keeps its own history depth.
    """
    if not profiles:
        return None
    first = {k: profiles[0].get(k) for k in COMPATIBILITY_KEYS}
    if any({k: p.get(k) for k in COMPATIBILITY_KEYS} != first for p in profiles[1:]):
        return None
    return dict(profiles[0])


def profile_from_rosbags(qos: Any) -> QosProfile:
    """One profile from a rosbags ``Qos`` (what rosbags' readers give per connection)."""

    def rmw_time(value: Any) -> dict[str, int]:
        return {"sec": int(value.sec), "nsec": int(value.nsec)}

    return {
        "history": _policy(qos.history),
        "depth": int(qos.depth),
        "reliability": _policy(qos.reliability),
        "durability": _policy(qos.durability),
        "deadline": rmw_time(qos.deadline),
        "lifespan": rmw_time(qos.lifespan),
        "liveliness": _policy(qos.liveliness),
        "liveliness_lease_duration": rmw_time(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }
