"""Every QoS profile of the bench, built in one place.

- :func:`rfl_qos`: the RFL topics the bench's own nodes publish (joint states, reference,
  ``/clock``): reliable, keep-last :data:`~rfl_plant_sim.common.wire.QOS_DEPTH`, transient-local
  in lock-step (docs/conventions.md, Lock-step protocol).
- :func:`loop_qos`: the real-time loop topic joint_states with the chosen reliability
  (docs/realtime.md).
- :func:`command_qos`: ``/rfl/voltage``, the one topic an outside controller publishes
  (docs/external_controller.md): as :func:`loop_qos` but volatile in both modes, so rclpy's and
  rclcpp's default publisher (reliable, volatile, depth 10) is compatible.
- :func:`stats_qos`: the JSON statistics (``/rfl/loop_stats``, ``/rfl/controller_stats``):
  reliable and transient-local, so a late subscriber still gets the newest (final) ones.
- :func:`start_qos`: the plant's start request (``/rfl/plant_start``).
- :func:`diagnostics_qos`: ``/diagnostics``: rclpy's default (reliable, volatile, depth 10), as
  the ROS diagnostics tools publish and subscribe it.

Compatibility: a subscription that asks for transient-local matches only transient-local
publishers; a volatile one matches both. Every transient-local topic here is published by the
bench's own nodes only.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rfl_plant_sim.common.wire import QOS_DEPTH

__all__ = [
    "RECORD_QOS_DEPTH",
    "RELIABILITIES",
    "START_QOS_DEPTH",
    "STATS_QOS_DEPTH",
    "command_qos",
    "diagnostics_qos",
    "loop_qos",
    "record_qos",
    "rfl_qos",
    "start_qos",
    "stats_qos",
]

#: The choices of the nodes' ``reliability`` parameter (real time only).
RELIABILITIES = ("reliable", "best_effort")
#: History depth of the statistics topics: a few messages, the newest matters.
STATS_QOS_DEPTH = 5
#: History depth of the start request (rclpy's usual default depth).
START_QOS_DEPTH = 10
#: History depth of ``/diagnostics`` (rclpy's default depth).
DIAGNOSTICS_QOS_DEPTH = 10
#: History depth of the recorder's loop subscriptions: 60 s of samples at 500 Hz. The DDS
#: reader's history, filled by the middleware's own threads, is what holds the messages of a
#: recorder whose process a loaded host starves; it grows as it fills (a few hundred bytes a
#: message), so the depth costs nothing until it is used.
RECORD_QOS_DEPTH = 30_000


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


def rfl_qos(lockstep: bool) -> QoSProfile:
    """The QoS of every RFL topic: reliable, keep-last ``QOS_DEPTH``.

    Parameters
    ----------
    lockstep
        In lock-step mode the topics are also transient-local, so a sample published before a
        subscriber finished discovery is still delivered and the handshake cannot stall (the
        plant publishes ``/clock`` and the reference node the first reference samples without
        waiting for their subscribers).

    Returns
    -------
    QoSProfile
        A new profile.
    """
    return _reliable(
        QOS_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE
    )


def loop_qos(reliability: str, lockstep: bool) -> QoSProfile:
    """QoS of joint_states: :func:`rfl_qos` with the chosen reliability.

    Parameters
    ----------
    reliability
        One of :data:`RELIABILITIES`; ``best_effort`` applies in real time only.
    lockstep
        Lock-step always uses the reliable, transient-local profile (its handshake needs it).

    Returns
    -------
    QoSProfile
        A new profile.

    Raises
    ------
    ValueError
        ``reliability`` is not one of :data:`RELIABILITIES`.
    """
    if reliability not in RELIABILITIES:
        raise ValueError(f"reliability must be one of {RELIABILITIES}, got {reliability!r}")
    qos = rfl_qos(lockstep)
    if not lockstep and reliability == "best_effort":
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


def record_qos(qos: QoSProfile) -> QoSProfile:
    """``qos`` for a recording subscription: the same profile, :data:`RECORD_QOS_DEPTH` deep
    (the depth of a subscription is its own: matching is unchanged).

    Parameters
    ----------
    qos
        A loop topic's profile (:func:`loop_qos`, :func:`command_qos`); left unchanged.

    Returns
    -------
    QoSProfile
        A new profile.
    """
    return QoSProfile(history=qos.history, depth=RECORD_QOS_DEPTH, reliability=qos.reliability,
                      durability=qos.durability)


def command_qos(reliability: str, lockstep: bool) -> QoSProfile:
    """QoS of ``/rfl/voltage``, publishers and subscriptions alike: :func:`loop_qos`, volatile.

    Volatile in lock-step too, unlike the other loop topics: a subscription asking for
    transient-local would refuse rclpy's and rclcpp's default publisher (reliable, volatile,
    depth 10), the QoS an outside controller most likely has. What transient-local gave the
    commands (one published before the plant or the recorder had matched its publisher was
    still delivered) the start-up handshake gives instead, from both ends of the match: the
    plant publishes sample 0 only once its voltage subscription matched a publisher, and a
    controller takes samples only once its publisher matched its subscribers (the controller
    node's ``min_command_subscribers``; docs/external_controller.md for outside controllers;
    docs/discovery.md).

    Parameters
    ----------
    reliability
        One of :data:`RELIABILITIES`; ``best_effort`` applies in real time only.
    lockstep
        Lock-step is always reliable (a lost command would stall the run).

    Returns
    -------
    QoSProfile
        A new profile.

    Raises
    ------
    ValueError
        ``reliability`` is not one of :data:`RELIABILITIES`.
    """
    qos = loop_qos(reliability, lockstep)
    qos.durability = DurabilityPolicy.VOLATILE
    return qos


def stats_qos() -> QoSProfile:
    """The QoS of the JSON statistics topics: reliable, transient-local, keep-last 5.

    Returns
    -------
    QoSProfile
        A new profile.
    """
    return _reliable(STATS_QOS_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL)


def start_qos() -> QoSProfile:
    """The QoS of ``/rfl/plant_start``: rclpy's default profile of depth 10.

    Returns
    -------
    QoSProfile
        A new profile (the same as passing the depth 10 to rclpy).
    """
    return QoSProfile(depth=START_QOS_DEPTH)


def diagnostics_qos() -> QoSProfile:
    """``/diagnostics``: reliable, volatile, keep-last :data:`DIAGNOSTICS_QOS_DEPTH` (the
    default profile of rclpy and of the ROS diagnostics tools, so any of them matches).
    """
    return _reliable(DIAGNOSTICS_QOS_DEPTH, DurabilityPolicy.VOLATILE)
