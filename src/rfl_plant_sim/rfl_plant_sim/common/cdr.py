"""Read sensor_msgs/JointState straight from its CDR bytes (the per-step cost; docs/realtime.md).

The bag reader uses the same functions on the recorded bytes, which are the wire bytes.

rclpy's deserialisation of a JointState builds a message, a header, a stamp and three Python
lists through the generated message classes, about 30 us per message on the lab machines; the
controller node receives two JointStates per sample. :func:`parse_joint_state` reads the same
fields from the wire bytes of a ``raw=True`` subscription with :mod:`struct` in a few
microseconds and returns a :class:`JointStateView` with the attributes the RFL nodes use
(``header.stamp.sec``/``nanosec``, ``position``, ``velocity``, ``effort``; ``name`` as a tuple).

Layout (XCDR1, OMG DDS-XTypes 7.4.3): a 4-byte encapsulation header (byte 1 bit 0: little
endian), then ``Header{Time{int32 sec, uint32 nanosec}, string frame_id}``, ``string[] name``,
``float64[] position, velocity, effort``. Strings are ``uint32 length`` (with the NUL) + bytes;
sequences are ``uint32 count`` + elements; every primitive is aligned to its size relative to
the end of the encapsulation header.
"""

from __future__ import annotations

import struct
from typing import Any

from rfl_plant_sim.common.errors import RflError

__all__ = ["CdrError", "JointStateView", "parse_float64", "parse_joint_state"]

_ORIGIN = 4  # alignment is relative to the end of the encapsulation header


class CdrError(RflError):
    """The bytes are not a well-formed JointState."""


class _Stamp:
    __slots__ = ("nanosec", "sec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec = sec
        self.nanosec = nanosec


class _Header:
    __slots__ = ("frame_id", "stamp")

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp = stamp
        self.frame_id = frame_id


class JointStateView:
    """The fields of one JointState (read-only use; tuples instead of arrays)."""

    __slots__ = ("effort", "header", "name", "position", "velocity")

    def __init__(
        self,
        header: _Header,
        name: tuple[str, ...],
        position: tuple[float, ...],
        velocity: tuple[float, ...],
        effort: tuple[float, ...],
    ) -> None:
        self.header = header
        self.name = name
        self.position = position
        self.velocity = velocity
        self.effort = effort


def _align(offset: int, size: int) -> int:
    rel = offset - _ORIGIN
    return offset + (-rel % size)


def parse_joint_state(data: bytes | memoryview, names: bool = False) -> JointStateView:
    """A :class:`JointStateView` of serialized JointState bytes (``names``: also decode names).

    Raises
    ------
    CdrError
        Truncated or malformed bytes.
    """
    try:
        e = "<" if data[1] & 1 else ">"
        sec, nanosec, flen = struct.unpack_from(e + "iII", data, 4)
        o = 16
        frame_id = bytes(data[o : o + flen - 1]).decode() if flen > 1 else ""
        o = _align(o + flen, 4)
        (count,) = struct.unpack_from(e + "I", data, o)
        o += 4
        joint_names = []
        for _ in range(count):
            o = _align(o, 4)
            (slen,) = struct.unpack_from(e + "I", data, o)
            if names:
                joint_names.append(bytes(data[o + 4 : o + 3 + slen]).decode())
            o += 4 + slen
        arrays: list[tuple[float, ...]] = []
        for _ in range(3):
            o = _align(o, 4)
            (count,) = struct.unpack_from(e + "I", data, o)
            o += 4
            if count:
                o = _align(o, 8)
                arrays.append(struct.unpack_from(f"{e}{count}d", data, o))
                o += 8 * count
            else:
                arrays.append(())
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise CdrError(f"not a JointState: {exc}") from exc
    return JointStateView(
        _Header(_Stamp(sec, nanosec), frame_id), tuple(joint_names), *arrays
    )


def parse_float64(data: bytes | memoryview) -> float:
    """The ``data`` of serialized std_msgs/Float64 bytes (one float64 right after the header).

    Raises
    ------
    CdrError
        Truncated bytes.
    """
    try:
        return struct.unpack_from("<d" if data[1] & 1 else ">d", data, _ORIGIN)[0]
    except (struct.error, IndexError) as exc:
        raise CdrError(f"not a Float64: {exc}") from exc


def joint_state_callback(callback: Any, msg_type: Any) -> Any:
    """A ``raw=True`` subscription callback that hands ``callback`` a :class:`JointStateView`
    (falling back to rclpy's deserialisation for bytes it cannot read).
    """
    from rclpy.serialization import deserialize_message

    def on_raw(data: bytes) -> None:
        try:
            msg: Any = parse_joint_state(data)
        except CdrError:
            msg = deserialize_message(data, msg_type)
        callback(msg)

    return on_raw
