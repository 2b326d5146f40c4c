"""rfl_plant_sim.common.cdr reads JointState bytes exactly like rclpy's deserialisation."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from rfl_plant_sim.common.cdr import CdrError, parse_joint_state


@pytest.mark.parametrize(
    ("names", "frame", "pos", "vel", "eff"),
    [
        (["base", "tip"], "", [0.1, -0.2], [0.3, 0.4], [0.5, 0.0]),
        (["base"], "abc", [1.5], [], []),
        ([], "world", [], [], []),
        (["a", "bb", "ccc"], "xy", [1.0, 2.0, 3.0], [4.0], [5.0, 6.0]),
        (["long_joint_name_here"], "f", [float("nan")], [float("inf")], [-0.0]),
    ],
)
def test_parse_matches_rclpy(names, frame, pos, vel, eff) -> None:
    msg = JointState()
    msg.name, msg.header.frame_id = names, frame
    msg.position, msg.velocity, msg.effort = pos, vel, eff
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_234_567, 999_999_999
    view = parse_joint_state(serialize_message(msg), names=True)
    assert (view.header.stamp.sec, view.header.stamp.nanosec) == (1_234_567, 999_999_999)
    assert view.header.frame_id == frame and list(view.name) == names
    for got, want in ((view.position, pos), (view.velocity, vel), (view.effort, eff)):
        assert [repr(v) for v in got] == [repr(float(v)) for v in want]


def test_truncated_bytes_raise() -> None:
    msg = JointState()
    msg.name, msg.position = ["base", "tip"], [0.1, 0.2]
    data = serialize_message(msg)
    with pytest.raises(CdrError):
        parse_joint_state(data[:30])
