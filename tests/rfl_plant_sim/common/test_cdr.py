"""rfl_plant_sim.common.cdr reads JointState bytes exactly like rclpy's deserialisation, and
writes bytes that rclpy and rosbags read back as the message.
"""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from rfl_plant_sim.common.cdr import CdrError, JointStateEncoder, parse_joint_state

#: (names, frame id, position, velocity, effort) of the layouts both directions are tested on:
#: the plant's and the reference node's, empty arrays and names, odd string lengths, non-finite.
LAYOUTS = [
    (["base", "tip"], "", [0.1, -0.2], [0.3, 0.4], [0.5, 0.0]),
    (["theta_ref"], "", [1.5], [], []),
    (["base"], "abc", [1.5], [], []),
    ([], "world", [], [], []),
    (["a", "bb", "ccc"], "xy", [1.0, 2.0, 3.0], [4.0], [5.0, 6.0]),
    (["long_joint_name_here"], "f", [float("nan")], [float("inf")], [-0.0]),
]


@pytest.mark.parametrize(("names", "frame", "pos", "vel", "eff"), LAYOUTS)
def test_parse_matches_rclpy(names, frame, pos, vel, eff) -> None:
    msg = JointState()
    msg.name, msg.header.frame_id = names, frame
    msg.position, msg.velocity, msg.effort = pos, vel, eff
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_234_567, 999_999_999
    view = parse_joint_state(serialize_message(msg))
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


def _joint_state(names: list[str], frame: str, pos: list[float], vel: list[float],
                 eff: list[float], sec: int) -> JointState:
    msg = JointState()
    msg.name, msg.header.frame_id = names, frame
    msg.position, msg.velocity, msg.effort = pos, vel, eff
    msg.header.stamp.sec = sec
    return msg


def test_messages_of_one_size_but_other_layouts_are_read_as_they_are() -> None:
    """The fast path reads a repeated layout; same-size messages whose names, frame id or
    split between velocity and effort differ are each read as rclpy reads them.
    """
    msgs = [
        _joint_state(["base", "tip"], "", [0.1, 0.2], [0.3, 0.4], [0.5], 1),
        _joint_state(["base", "tip"], "", [1.1, 1.2], [1.3, 1.4], [1.5], 2),  # the same layout
        _joint_state(["bass", "top"], "", [2.1, 2.2], [2.3, 2.4], [2.5], 3),  # other names
        _joint_state(["base", "tip"], "", [3.1, 3.2], [3.3], [3.4, 3.5], 4),  # other split
        _joint_state(["base", "tip"], "w", [4.1, 4.2], [4.3, 4.4], [4.5], 5),  # a frame id
        _joint_state(["base", "tip"], "", [5.1, 5.2], [5.3, 5.4], [5.5], 6),
    ]
    datas = [serialize_message(m) for m in msgs]
    assert len(set(map(len, datas[:4]))) == 1  # one size: the fast path is tried on each
    for msg, data in zip(msgs * 2, datas * 2):
        view = parse_joint_state(data)
        assert view.header.stamp.sec == msg.header.stamp.sec
        assert view.header.frame_id == msg.header.frame_id and list(view.name) == msg.name
        assert (list(view.position), list(view.velocity), list(view.effort)) == (
            list(msg.position), list(msg.velocity), list(msg.effort))


@pytest.mark.parametrize(("names", "frame", "pos", "vel", "eff"), LAYOUTS)
def test_encoder_writes_what_rclpy_and_rosbags_read_as_the_message(names, frame, pos, vel,
                                                                   eff) -> None:
    """Every message of an encoder, with changing stamps and values, is read back as the
    message by rclpy and by rosbags (the bag reader's library, strict about the size), and is
    the bytes rosbags writes for it (zero padding).
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    encoder = JointStateEncoder(names, len(pos), len(vel), len(eff), frame_id=frame)
    for sec, nanosec, scale in ((0, 0, 1.0), (1_234_567, 999_999_999, -3.0), (-5, 1, 0.5)):
        want = [[scale * v for v in values] for values in (pos, vel, eff)]
        data = encoder.encode(sec, nanosec, *want)
        for back in (deserialize_message(data, JointState),
                     store.deserialize_cdr(data, "sensor_msgs/msg/JointState")):
            assert (back.header.stamp.sec, back.header.stamp.nanosec) == (sec, nanosec)
            assert back.header.frame_id == frame and list(back.name) == names
            for got, values in zip((back.position, back.velocity, back.effort), want):
                assert [repr(float(v)) for v in got] == [repr(v) for v in values]
        # byte for byte what rosbags writes for it: the size, the fields, the padding zero
        assert data == bytes(store.serialize_cdr(back, "sensor_msgs/msg/JointState"))


def test_encoder_refuses_arrays_of_other_lengths() -> None:
    encoder = JointStateEncoder(["base", "tip"], 2, 2, 1)
    with pytest.raises(CdrError, match=r"lengths \(2, 1, 2\)"):
        encoder.encode(0, 0, (0.1, 0.2), (0.3,), (0.4, 0.5))
