"""Bag I/O without ROS: rosbag2 directories with MCAP storage, written and read with rosbags.

:class:`BagWriter` takes CDR bytes (straight from ``raw=True`` subscriptions) and writes them
at their log time (ns). :func:`read_run` turns a recorded run into a
:class:`~rfl_plant_sim.common.records.RunRecord` in the analysis units (deg, deg/s, V).
:func:`bag_info` summarises a bag. :func:`repair_bag` recovers every finished chunk of a bag
whose writer died before ``close()``.
"""

from __future__ import annotations

from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.bag.format import COMPRESSIONS, RFL_TOPIC_TYPES, typestore
from rfl_msgs_tools.bag.info import BagInfo, bag_info
from rfl_msgs_tools.bag.reader import iter_messages, open_reader, read_run
from rfl_msgs_tools.bag.repair import repair_bag
from rfl_msgs_tools.bag.writer import BagWriter, record_to_bag, write_messages

__all__ = [
    "COMPRESSIONS",
    "RFL_TOPIC_TYPES",
    "BagError",
    "BagInfo",
    "BagWriter",
    "bag_info",
    "iter_messages",
    "open_reader",
    "read_run",
    "record_to_bag",
    "repair_bag",
    "typestore",
    "write_messages",
]
