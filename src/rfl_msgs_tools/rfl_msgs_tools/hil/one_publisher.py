"""One publisher per loop topic, as ``rfl hil`` enforces it (docs/faults.md).

Before the start a run refuses a second node publishing commands on its domain; during a
lock-step run the first message of a second publisher on any loop topic the recorder sees
ends the run. In real time the nodes refuse and count such messages and the run goes on.
"""

from __future__ import annotations

from typing import Any

from rfl_msgs_tools.hil.errors import HilError, HilFault
from rfl_plant_sim.common.publisher_binding import endpoint_nodes
from rfl_plant_sim.common.wire import VOLTAGE_TOPIC, relative

__all__ = ["check_one_publisher", "check_sole_commander"]


def check_sole_commander(node: Any) -> None:
    """Raise :class:`HilError` while more than one node publishes on the commands topic
    (seen from ``node``'s view of the graph): a run takes the commands of one controller.
    """
    infos = node.get_publishers_info_by_topic(relative(VOLTAGE_TOPIC))
    if len(infos) > 1:
        raise HilError(f"{len(infos)} publishers on {VOLTAGE_TOPIC} ({endpoint_nodes(infos)}): "
                       "a run takes "
                       "the commands of one controller; stop the other or use another "
                       "ROS_DOMAIN_ID")


def check_one_publisher(recorder: Any, lockstep: bool) -> None:
    """Lock-step: raise :class:`HilFault` (exit 1) once the recorder refused a second publisher
    on a loop topic (a second controller, reference or plant would make the run another run).
    In real time the refused messages are only counted: the plant runs on.
    """
    line = recorder.foreign_line() if lockstep else None
    if line is not None:
        raise HilFault(f"lock-step needs exactly one publisher per loop topic: {line}; "
                       "run stopped")
