"""Reading bags: open one, iterate its messages, or read a run into analysis units.

Every bag is verified when it opens (:func:`verify_bag`: chunk, data-section and summary CRCs,
docs/bags.md): a damaged one is refused with one line naming the chunk and its time range.
:func:`read_run` turns a recorded run into a :class:`~rfl_plant_sim.common.records.RunRecord`
in deg, deg/s and V (docs/conventions.md, Units).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rfl_msgs_tools.bag.errors import BagError, damaged_bag
from rfl_msgs_tools.bag.format import RFL_TOPIC_TYPES, stamp_ns, typestore
from rfl_msgs_tools.bag.integrity import FileCheck, check_file, damage_line
from rfl_plant_sim.common.cdr import parse_float64, parse_joint_state
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.common.wire import (
    DEG_PER_RAD,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
)

__all__ = ["bag_files", "check_bag", "iter_messages", "open_reader", "read_run", "verify_bag"]


def bag_files(path: Path) -> list[Path]:
    """The MCAP files of a bag directory (or the file itself)."""
    return sorted(path.glob("*.mcap")) if path.is_dir() else [path]


def check_bag(path: str | Path) -> list[FileCheck]:
    """The integrity verdict on each MCAP file of a bag
    (:func:`~rfl_msgs_tools.bag.integrity.check_file`).
    """
    return [check_file(f) for f in bag_files(Path(path)) if f.suffix == ".mcap"]


def verify_bag(path: str | Path) -> list[FileCheck]:
    """:func:`check_bag`, refusing a bag with a damaged chunk, index, summary or data section.

    Raises
    ------
    BagError
        One line naming the first damaged chunk and its time range (or the damaged part of
        the file), and pointing to ``rfl bag repair``.
    """
    path = Path(path)
    checks = check_bag(path)
    for check in checks:
        line = damage_line(check)
        if line is not None:
            raise BagError(f"{line}; 'rfl bag repair {path}' keeps what verifies")
    return checks


def _closed_file_damage(path: Path) -> str | None:
    """The damage line of the first closed MCAP file of ``path`` that fails a check."""
    try:
        checks = check_bag(path)
    except OSError:
        return None
    for check in checks:
        line = damage_line(check)
        if check.closed and line is not None:
            return line
    return None


def _opened(path: Path) -> Any:
    """An opened ``AnyReader`` of ``path``: with the types the bag defines (rosbag2 has written
    them since Iron, and so do RFL bags), else with the shared typestore, whose standard types
    take a tenth of a second to build.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    reader = AnyReader([path])
    try:
        reader.open()
    except AnyReaderError:  # no definitions in the bag, or not readable: the second says which
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    return reader


def open_reader(path: Path, verify: bool = True) -> Any:
    """An opened rosbags ``AnyReader`` of the bag ``path``; the caller closes it.

    Parameters
    ----------
    path
        The bag directory (or MCAP file).
    verify
        Check every CRC first (:func:`verify_bag`); False only for a caller that reports
        damage itself (``rfl bag info``).

    Raises
    ------
    BagError
        The bag does not exist, does not open (e.g. a recorder killed before its footer: the
        message points to ``rfl bag repair``) or fails a CRC.
    """
    if not path.exists():
        raise BagError(f"{path}: bag not found")
    try:
        reader = _opened(path)
    except Exception as exc:  # rosbags raises several reader error types
        damage = _closed_file_damage(path)  # a closed file that fails a CRC: say where
        if damage is not None:
            raise BagError(f"{damage}; 'rfl bag repair {path}' keeps what verifies") from exc
        raise BagError(
            f"{path}: not a readable rosbag2 bag ({exc}); "
            f"if its recorder was killed, try 'rfl bag repair {path}'"
        ) from exc
    if verify:
        try:
            verify_bag(path)
        except BaseException:
            reader.close()
            raise
    return reader


def iter_messages(path: str | Path, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, log_time_ns, message)`` for the given topics, in log-time order."""
    path = Path(path)
    reader = open_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)
    except Exception as exc:  # a damaged chunk or message: rosbags raises many types
        raise damaged_bag(path, exc) from exc
    finally:
        reader.close()


def _require_topics(path: Path, reader: Any, needed: dict[str, str]) -> None:
    present = {c.topic: c.msgtype for c in reader.connections}
    for topic, msgtype in needed.items():
        if topic not in present:
            raise BagError(f"{path}: no topic {topic} ({msgtype}) in the bag")
        if present[topic] != msgtype:
            raise BagError(f"{path}: topic {topic} has type {present[topic]}, expected {msgtype}")


def _read_messages(path: Path, require_reference: bool) -> tuple[
        list[tuple[int, tuple[float, ...]]], list[tuple[int, float]], int, list[float]]:
    """The bag's samples ``(stamp ns, (θ, α, θ', α' rad and rad/s, u_prev V))``, references
    ``(stamp ns, θ_ref rad)``, the count of references without a position, and the commands
    (V), in bag order.

    Raises
    ------
    BagError
        A needed topic is missing, a sample lacks its fields, or the data is damaged.
    """
    reader = open_reader(path)
    try:
        needed = {JOINT_STATES_TOPIC: RFL_TOPIC_TYPES[JOINT_STATES_TOPIC]}
        if require_reference:
            needed[REFERENCE_TOPIC] = RFL_TOPIC_TYPES[REFERENCE_TOPIC]
        _require_topics(path, reader, needed)
        present = {c.topic: c.msgtype for c in reader.connections}
        states: list[tuple[int, tuple[float, ...]]] = []
        refs: list[tuple[int, float]] = []
        skipped_refs = 0  # reference messages without a position: counted, not used
        volts: list[float] = []
        # rosbag2 stores the CDR wire bytes: read them as the nodes do (common.cdr), several
        # times faster than deserialising whole messages; other bags through rosbags
        cdr = bool(getattr(reader, "is2", False))
        topics = (JOINT_STATES_TOPIC, REFERENCE_TOPIC, VOLTAGE_TOPIC)
        for conn, _t, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic in topics]
        ):
            if present[conn.topic] != RFL_TOPIC_TYPES[conn.topic]:
                continue
            if conn.topic == VOLTAGE_TOPIC:
                volts.append(parse_float64(raw) if cdr
                             else float(reader.deserialize(raw, conn.msgtype).data))
                continue
            msg = parse_joint_state(raw) if cdr else reader.deserialize(raw, conn.msgtype)
            if conn.topic == JOINT_STATES_TOPIC:
                if len(msg.position) < 2 or len(msg.velocity) < 2 or len(msg.effort) < 1:
                    raise BagError(f"{path}: a {JOINT_STATES_TOPIC} message lacks base/tip fields")
                states.append((stamp_ns(msg), (msg.position[0], msg.position[1],
                                               msg.velocity[0], msg.velocity[1],
                                               msg.effort[0])))
            elif conn.topic == REFERENCE_TOPIC:
                if len(msg.position) < 1:
                    skipped_refs += 1
                    continue
                refs.append((stamp_ns(msg), msg.position[0]))
    except BagError:
        raise
    except Exception as exc:  # a damaged chunk or message: rosbags raises many types
        raise damaged_bag(path, exc) from exc
    finally:
        reader.close()
    return states, refs, skipped_refs, volts


def read_run(path: str | Path, require_reference: bool = False) -> RunRecord:
    """Read a closed-loop (or open-loop) run from a bag into analysis units.

    Samples are the ``/rfl/joint_states`` messages ordered by header stamp, with times relative
    to the first one. The reference is the ``/rfl/reference`` sample applying at each sample
    time (zero-order hold of the stamped samples). ``command_v`` is the k-th ``/rfl/voltage``
    message where the bag holds one per sample, else the applied voltage.
    """
    path = Path(path)
    states, refs, skipped_refs, volts = _read_messages(path, require_reference)
    if len(states) < 2:
        raise BagError(f"{path}: {len(states)} {JOINT_STATES_TOPIC} messages; need at least 2")
    states.sort(key=lambda s: s[0])
    stamps = np.array([s[0] for s in states], dtype=np.int64)
    data = np.array([s[1] for s in states], dtype=np.float64)
    ref = np.full(stamps.size, math.nan)
    if refs:
        refs.sort(key=lambda r: r[0])
        r_stamps = np.array([r[0] for r in refs], dtype=np.int64)
        r_vals = np.array([r[1] for r in refs]) * DEG_PER_RAD
        idx = np.searchsorted(r_stamps, stamps, side="right") - 1
        ok = idx >= 0
        ref[ok] = r_vals[idx[ok]]
    elif require_reference:
        raise BagError(f"{path}: no {REFERENCE_TOPIC} messages")
    applied = np.append(data[1:, 4], math.nan)
    command = np.array(volts) if len(volts) == stamps.size else applied
    return RunRecord(
        t_s=(stamps - stamps[0]) / NS_PER_S,
        theta_deg=data[:, 0] * DEG_PER_RAD,
        alpha_deg=data[:, 1] * DEG_PER_RAD,
        theta_rate_deg_s=data[:, 2] * DEG_PER_RAD,
        alpha_rate_deg_s=data[:, 3] * DEG_PER_RAD,
        u_prev_v=data[:, 4],
        command_v=command,
        ref_deg=ref,
        meta={"source": str(path), "first_stamp_ns": int(stamps[0]),
              "skipped_references": skipped_refs},
    )
