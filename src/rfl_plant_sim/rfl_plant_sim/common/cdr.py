"""Read and write sensor_msgs/JointState as CDR bytes (the per-step cost; docs/realtime.md).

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

A stream of one publisher repeats its layout: the same frame id, names and array lengths, so
the same bytes up to the position count and the same size. The first message of a layout is
read field by field; its layout is kept (per message size, at most :data:`MAX_LAYOUTS`), and a
later message of that size whose bytes up to the position count are the same is read with one
precompiled :class:`struct.Struct` from there on, its two other counts checked. Both paths
give the same fields.

Writing goes the other way: rclpy's publication of a JointState message converts the message,
its header and three Python lists to C before it serialises them, about 10 us per message
here; publishing bytes (``Publisher.publish(bytes)``, rclpy's ``publish_raw``) hands the
middleware the CDR as it is, about 3 us. :class:`JointStateEncoder` lays out the bytes of one
layout once (padding zero), then writes each message's stamp and arrays into them with two
precompiled :class:`struct.Struct` packs. Subscribers read them as the message rclpy would have
sent (``rclpy.serialization.serialize_message`` is no template: its buffer carries
uninitialised padding and trailing bytes, which rosbags' reader refuses).
"""

from __future__ import annotations

import struct
from typing import Any

from rfl_plant_sim.common.errors import RflError

__all__ = [
    "MAX_LAYOUTS",
    "CdrError",
    "JointStateEncoder",
    "JointStateView",
    "parse_float64",
    "parse_joint_state",
]

_ORIGIN = 4  # alignment is relative to the end of the encapsulation header
#: Layouts kept for the fast path (streams of other layouts, beyond it, start the table again).
MAX_LAYOUTS = 64
_STAMP = {"<": struct.Struct("<iI"), ">": struct.Struct(">iI")}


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


class _Layout:
    """What messages of one layout share: the bytes from the frame id's length to the position
    count (``prefix``, from offset 12), the decoded frame id and names, and the arrays' tail.
    """

    __slots__ = ("counts", "encoding", "frame_id", "names", "prefix", "stamp", "start", "tail")

    def __init__(self, data: bytes | memoryview, start: int, frame_id: str,
                 names: tuple[str, ...], fields: list[tuple[int, str]],
                 counts: tuple[int, int, int], endian: str) -> None:
        self.encoding = data[1]
        self.prefix = bytes(data[12:start])
        self.start = start
        self.frame_id = frame_id
        self.names = names
        self.counts = counts
        self.stamp = _STAMP[endian]
        fmt, at = endian, start
        for offset, code in fields:  # (offset, struct code) in order; gaps are padding
            fmt += f"{offset - at}x{code}" if offset > at else code
            at = offset + struct.calcsize("<" + code)
        self.tail = struct.Struct(fmt)


_layouts: dict[int, _Layout] = {}


def _fast(data: bytes | memoryview, layout: _Layout) -> JointStateView | None:
    """The message read with ``layout``, or None if its bytes are not of that layout."""
    if data[1] != layout.encoding or data[12 : layout.start] != layout.prefix:
        return None
    values = layout.tail.unpack_from(data, layout.start)
    n_pos, n_vel, n_eff = layout.counts
    if values[n_pos] != n_vel or values[n_pos + 1 + n_vel] != n_eff:
        return None
    sec, nanosec = layout.stamp.unpack_from(data, 4)
    return JointStateView(
        _Header(_Stamp(sec, nanosec), layout.frame_id), layout.names, values[:n_pos],
        values[n_pos + 1 : n_pos + 1 + n_vel], values[n_pos + 2 + n_vel :],
    )


def parse_joint_state(data: bytes | memoryview) -> JointStateView:
    """A :class:`JointStateView` of serialized JointState bytes.

    Raises
    ------
    CdrError
        Truncated or malformed bytes.
    """
    layout = _layouts.get(len(data))
    if layout is not None:
        view = _fast(data, layout)
        if view is not None:
            return view
    return _parse(data)


def _parse(data: bytes | memoryview) -> JointStateView:
    """:func:`parse_joint_state` field by field; keeps the message's layout for the fast path."""
    view, layout = _read(data)
    if len(_layouts) >= MAX_LAYOUTS:
        _layouts.clear()
    _layouts[len(data)] = layout
    return view


def _read(data: bytes | memoryview) -> tuple[JointStateView, _Layout]:
    """The message field by field, and its layout."""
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
            joint_names.append(bytes(data[o + 4 : o + 3 + slen]).decode())
            o += 4 + slen
        arrays: list[tuple[float, ...]] = []
        fields: list[tuple[int, str]] = []  # the tail after the position count, for the layout
        start = 0
        for k in range(3):
            o = _align(o, 4)
            (count,) = struct.unpack_from(e + "I", data, o)
            if k == 0:
                start = o + 4
            else:
                fields.append((o, "I"))
            o += 4
            if count:
                o = _align(o, 8)
                arrays.append(struct.unpack_from(f"{e}{count}d", data, o))
                fields.append((o, f"{count}d"))
                o += 8 * count
            else:
                arrays.append(())
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise CdrError(f"not a JointState: {exc}") from exc
    names = tuple(joint_names)
    layout = _Layout(data, start, frame_id, names, fields,
                     (len(arrays[0]), len(arrays[1]), len(arrays[2])), e)
    return JointStateView(_Header(_Stamp(sec, nanosec), frame_id), names, *arrays), layout


class JointStateEncoder:
    """The CDR bytes of JointStates of one layout: fixed names, frame id and array lengths.

    Parameters
    ----------
    names
        The joint names every message carries.
    position, velocity, effort
        How many values each array holds.
    frame_id
        The header's frame id.
    """

    __slots__ = ("_buffer", "_counts", "_stamp", "_start", "_tail")

    def __init__(self, names: tuple[str, ...] | list[str], position: int, velocity: int,
                 effort: int, frame_id: str = "") -> None:
        # The layout of the module docstring, little endian, padding zero: the header and
        # names up to the position count, then the arrays at their alignment (zeros here).
        out = bytearray(b"\x00\x01\x00\x00") + bytes(8)  # encapsulation, stamp

        def string(text: str) -> None:
            raw = text.encode() + b"\x00"
            out.extend(bytes(_align(len(out), 4) - len(out)))
            out.extend(struct.pack("<I", len(raw)) + raw)

        string(frame_id)
        out.extend(bytes(_align(len(out), 4) - len(out)) + struct.pack("<I", len(names)))
        for name in names:
            string(name)
        for count in (position, velocity, effort):
            out.extend(bytes(_align(len(out), 4) - len(out)) + struct.pack("<I", count))
            if count:
                out.extend(bytes(_align(len(out), 8) - len(out) + 8 * count))
        _, layout = _read(out)
        self._buffer = out
        self._stamp = layout.stamp
        self._tail = layout.tail
        self._start = layout.start
        self._counts = (position, velocity, effort)

    def encode(self, sec: int, nanosec: int, position: tuple[float, ...] | list[float],
               velocity: tuple[float, ...] | list[float] = (),
               effort: tuple[float, ...] | list[float] = ()) -> bytes:
        """One message: stamp ``sec``/``nanosec`` and the arrays (lengths as constructed).

        Raises
        ------
        CdrError
            An array of another length than the encoder's.
        """
        if (len(position), len(velocity), len(effort)) != self._counts:
            raise CdrError(
                f"JointState arrays of lengths {(len(position), len(velocity), len(effort))}, "
                f"the encoder writes {self._counts}")
        buffer = self._buffer
        self._stamp.pack_into(buffer, 4, sec, nanosec)
        self._tail.pack_into(buffer, self._start, *position, self._counts[1], *velocity,
                             self._counts[2], *effort)
        return bytes(buffer)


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
