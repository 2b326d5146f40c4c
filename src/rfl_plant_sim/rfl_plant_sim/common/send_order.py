"""Which sample a lock-step command answers, from when it was sent (its DDS source timestamp).

A lock-step command carries no stamp (``std_msgs/Float64``): the plant takes the first command
after it published sample k as the answer to k and steps. A controller that sends more than one
command per sample would otherwise have its extra commands taken as the answers to the next
samples, re-timing the run (the plant stepping on commands computed for earlier samples).
Causality tells them apart: a command for sample k cannot have been sent before sample k was
published. The writer's source timestamp, which DDS hands the subscription with each message
(``source_timestamp`` of rclpy's message info, ns on the system clock), says when it was sent;
a command sent before the plant published its current sample answers an earlier one.

The rule needs the controller's clock and the plant's to agree to better than one round trip:
the same host (``rfl hil`` keeps discovery on it, docs/security.md), or clocks kept in step by
PTP. A step of the system clock backwards while a sample's command is in flight (a round trip,
well under a millisecond on one host) makes that command look early: it is refused, and the
lock-step watchdog ends the run with a fault, never a silent wrong run. A message without a
source timestamp (an RMW that gives none) is taken as an answer.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["SOURCE_TIMESTAMP", "sent_before", "source_timestamp_ns"]

#: The message-info key of the writer's send time, ns since the epoch (system clock).
SOURCE_TIMESTAMP = "source_timestamp"


def source_timestamp_ns(info: Mapping[str, Any] | None) -> int | None:
    """The writer's send time of a message, ns (system clock), or None when the RMW gave none."""
    try:
        value = int(info[SOURCE_TIMESTAMP])  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        return None
    return value if value > 0 else None


def sent_before(info: Mapping[str, Any] | None, moment_ns: int) -> bool:
    """Whether the message of ``info`` was sent before ``moment_ns`` (system clock, ns).

    False when the RMW gave no source timestamp: such a message is taken as it comes.
    """
    sent = source_timestamp_ns(info)
    return sent is not None and sent < moment_ns
