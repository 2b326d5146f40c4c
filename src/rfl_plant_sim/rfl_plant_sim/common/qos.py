"""Every QoS profile of the bench, built in one place.

- :func:`rfl_qos`: the RFL topics (joint states, voltage, reference, ``/clock``): reliable,
  keep-last :data:`~rfl_plant_sim.common.wire.QOS_DEPTH`, transient-local in lock-step
  (docs/conventions.md, Lock-step protocol).
- :func:`loop_qos`: the real-time loop topics (joint states, voltage) with the chosen
  reliability (docs/realtime.md).
- :func:`stats_qos`: the JSON statistics (``/rfl/loop_stats``, ``/rfl/controller_stats``):
  reliable and transient-local, so a late subscriber still gets the newest (final) ones.
- :func:`start_qos`: the plant's start request (``/rfl/plant_start``).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rfl_plant_sim.common.wire import QOS_DEPTH

__all__ = [
    "RELIABILITIES",
    "START_QOS_DEPTH",
    "STATS_QOS_DEPTH",
    "loop_qos",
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
        subscriber finished discovery is still delivered and the handshake cannot stall.

    Returns
    -------
    QoSProfile
        A new profile.
    """
    return _reliable(
        QOS_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE
    )


def loop_qos(reliability: str, lockstep: bool) -> QoSProfile:
    """QoS of joint_states/voltage: :func:`rfl_qos` with the chosen reliability.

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
