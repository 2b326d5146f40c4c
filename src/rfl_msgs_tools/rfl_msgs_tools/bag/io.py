"""Bag I/O without ROS: rosbag2 directories with MCAP storage, written and read with rosbags.

:class:`BagWriter` takes CDR bytes (straight from ``raw=True`` subscriptions) and writes them
at their log time (ns). :func:`read_run` turns a recorded run into a :class:`RunRecord` in the
analysis units (deg, deg/s, V). :func:`bag_info` summarises a bag. :func:`repair_bag` recovers
every finished chunk of a bag whose writer died before ``close()`` (SPEC §3).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    DEG_PER_RAD,
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
)

__all__ = [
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
    "write_messages",
]

RFL_TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES_TOPIC: "sensor_msgs/msg/JointState",
    VOLTAGE_TOPIC: "std_msgs/msg/Float64",
    REFERENCE_TOPIC: "sensor_msgs/msg/JointState",
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
}
COMPRESSIONS = ("none", "zstd")


class BagError(ValueError):
    """A bag is missing, unreadable, or lacks the topics or types an analysis needs."""


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


class BagWriter:
    """Write a rosbag2 directory (version 9, MCAP storage) from CDR bytes.

    ``__init__`` only checks its arguments; :meth:`open` creates the bag and :meth:`close`
    writes its footer and metadata. Use as a context manager.

    Parameters
    ----------
    path
        The bag directory to create; it must not exist.
    topics
        Topic name -> message type (``sensor_msgs/msg/JointState``).
    compression
        ``none`` or ``zstd`` (zstd-compressed MCAP chunks, which every MCAP reader handles).
    chunk_interval_s
        Crash safety: finish the open MCAP chunk and hand it to the OS at least this often
        (wall clock, checked on every write and by :meth:`flush`). rosbags itself closes a chunk
        only every 1 MiB (≈ 7 s of a 500 Hz run) and keeps it in memory until then; with an
        interval a writer killed by SIGKILL loses at most the last interval, which
        :func:`repair_bag` shows. None keeps rosbags' size-only chunking (offline writers).
    """

    def __init__(
        self,
        path: str | Path,
        topics: dict[str, str],
        compression: str = "none",
        chunk_interval_s: float | None = None,
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: already exists; choose a new bag directory")
        if compression not in COMPRESSIONS:
            raise BagError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if not topics:
            raise BagError("a bag needs at least one topic")
        if chunk_interval_s is not None and not (chunk_interval_s > 0):
            raise BagError(f"chunk_interval_s must be positive, got {chunk_interval_s!r}")
        self.topics = dict(topics)
        self.compression = compression
        self.chunk_interval_s = chunk_interval_s
        self.chunks_flushed = 0
        self._last_flush = time.monotonic()
        self.counts: dict[str, int] = {t: 0 for t in topics}
        self._writer: Any = None
        self._connections: dict[str, Any] = {}

    def open(self) -> BagWriter:
        """Create the bag directory and its connections."""
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self.path.parent.mkdir(parents=True, exist_ok=True)
        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compression == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        store = _typestore()
        for topic, msgtype in self.topics.items():
            self._connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
        self._writer = writer
        return self

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized (CDR) message logged at ``log_time_ns``."""
        self._writer.write(self._connections[topic], int(log_time_ns), data)
        self.counts[topic] += 1
        if (
            self.chunk_interval_s is not None
            and time.monotonic() - self._last_flush >= self.chunk_interval_s
        ):
            self.flush()

    def flush(self) -> bool:
        """Finish the open chunk (if it holds messages) and write it to the file now.

        Everything written before this call survives a SIGKILL of the writer: the MCAP stream
        reader of :func:`repair_bag` recovers every finished chunk. Returns True if a chunk was
        written. Uses rosbags' ``McapWriter.close_chunk`` (rosbags 0.10/0.11), the hook its own
        1 MiB limit calls; the chunk index stays in memory for the footer as usual.
        """
        self._last_flush = time.monotonic()
        storage = getattr(self._writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        if chunk is None or not hasattr(storage, "close_chunk"):
            return False  # not an MCAP writer of the expected shape: size-only chunking
        if not chunk.msgs:  # schema/channel records only, or empty: nothing to save yet
            return False
        storage.close_chunk()
        storage.bio.flush()
        self.chunks_flushed += 1
        return True

    @property
    def is_open(self) -> bool:
        """True between open() and close()."""
        return self._writer is not None

    def close(self) -> None:
        """Finish the bag (footer, metadata.yaml). Safe to call twice."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_messages(
    path: str | Path,
    messages: list[tuple[str, int, Any]],
    topics: dict[str, str] | None = None,
    compression: str = "none",
) -> Path:
    """Serialize message objects ``(topic, log_time_ns, msg)`` of the rosbags typestore into a bag."""
    store = _typestore()
    topics = topics or {t: RFL_TOPIC_TYPES[t] for t in {m[0] for m in messages}}
    with BagWriter(path, topics, compression) as writer:
        for topic, t_ns, msg in messages:
            writer.write(topic, t_ns, store.serialize_cdr(msg, topics[topic]))
    return Path(path)


def record_to_bag(record: RunRecord, path: str | Path, compression: str = "none") -> Path:
    """Write a run as the graph would record it: joint_states, voltage and (if any) reference.

    Each message is logged at its sample time; ``/rfl/voltage`` carries ``command_v``.
    """
    store = _typestore()
    JointState = store.types["sensor_msgs/msg/JointState"]
    Float64 = store.types["std_msgs/msg/Float64"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    topics = {t: RFL_TOPIC_TYPES[t] for t in (JOINT_STATES_TOPIC, VOLTAGE_TOPIC)}
    has_ref = bool(np.any(np.isfinite(record.ref_deg)))
    if has_ref:
        topics[REFERENCE_TOPIC] = RFL_TOPIC_TYPES[REFERENCE_TOPIC]
    names = np.array(["base", "tip"])
    with BagWriter(path, topics, compression) as writer:
        for k in range(record.n_samples):
            t_ns = int(round(record.t_s[k] * 1e9))
            header = Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000),
                            frame_id="")
            state = JointState(
                header=header,
                name=list(names),
                position=np.array([record.theta_deg[k], record.alpha_deg[k]]) / DEG_PER_RAD,
                velocity=np.array([record.theta_rate_deg_s[k], record.alpha_rate_deg_s[k]])
                / DEG_PER_RAD,
                effort=np.array([record.u_prev_v[k], 0.0]),
            )
            writer.write(JOINT_STATES_TOPIC, t_ns,
                         store.serialize_cdr(state, RFL_TOPIC_TYPES[JOINT_STATES_TOPIC]))
            if has_ref and math.isfinite(record.ref_deg[k]):
                ref = JointState(header=header, name=["base"],
                                 position=np.array([record.ref_deg[k] / DEG_PER_RAD]),
                                 velocity=np.zeros(0), effort=np.zeros(0))
                writer.write(REFERENCE_TOPIC, t_ns,
                             store.serialize_cdr(ref, RFL_TOPIC_TYPES[REFERENCE_TOPIC]))
            writer.write(VOLTAGE_TOPIC, t_ns + 1,
                         store.serialize_cdr(Float64(data=float(record.command_v[k])),
                                             RFL_TOPIC_TYPES[VOLTAGE_TOPIC]))
    return Path(path)


def open_reader(path: Path) -> Any:
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise BagError(f"{path}: bag not found")
    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several reader error types
        raise BagError(
            f"{path}: not a readable rosbag2 bag ({exc}); "
            f"if its recorder was killed, try 'rfl bag repair {path}'"
        ) from exc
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
        raise _damaged(path, exc) from exc
    finally:
        reader.close()


def _damaged(path: Path, exc: Exception) -> BagError:
    """The one-line error for a bag whose index opened but whose data does not decode."""
    detail = str(exc).splitlines()[0] if str(exc) else ""
    return BagError(
        f"{path}: damaged bag data ({type(exc).__name__}{': ' + detail if detail else ''}); "
        f"'rfl bag repair {path}' recovers the readable chunks"
    )


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag: per topic, its type and message count; the log-time span."""

    path: str
    topics: dict[str, dict[str, Any]]
    start_ns: int
    end_ns: int
    storage: str

    @property
    def duration_s(self) -> float:
        """Log-time span, s."""
        return (self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": self.path,
            "storage": self.storage,
            "duration_s": self.duration_s,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "topics": self.topics,
        }


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts and duration of a bag."""
    path = Path(path)
    reader = open_reader(path)
    try:
        topics = {
            c.topic: {"type": c.msgtype, "count": int(c.msgcount)} for c in reader.connections
        }
        return BagInfo(
            path=str(path),
            topics=topics,
            start_ns=int(reader.start_time),
            end_ns=int(reader.end_time),
            storage="mcap" if any(path.glob("*.mcap")) else "sqlite3",
        )
    finally:
        reader.close()


def _require_topics(path: Path, reader: Any, needed: dict[str, str]) -> None:
    present = {c.topic: c.msgtype for c in reader.connections}
    for topic, msgtype in needed.items():
        if topic not in present:
            raise BagError(f"{path}: no topic {topic} ({msgtype}) in the bag")
        if present[topic] != msgtype:
            raise BagError(f"{path}: topic {topic} has type {present[topic]}, expected {msgtype}")


def read_run(path: str | Path, require_reference: bool = False) -> RunRecord:
    """Read a closed-loop (or open-loop) run from a bag into analysis units.

    Samples are the ``/rfl/joint_states`` messages ordered by header stamp, with times relative
    to the first one. The reference is the ``/rfl/reference`` sample applying at each sample
    time (zero-order hold of the stamped samples). ``command_v`` is the k-th ``/rfl/voltage``
    message where the bag holds one per sample, else the applied voltage.
    """
    path = Path(path)
    reader = open_reader(path)
    try:
        needed = {JOINT_STATES_TOPIC: RFL_TOPIC_TYPES[JOINT_STATES_TOPIC]}
        if require_reference:
            needed[REFERENCE_TOPIC] = RFL_TOPIC_TYPES[REFERENCE_TOPIC]
        _require_topics(path, reader, needed)
        present = {c.topic: c.msgtype for c in reader.connections}
        states: list[tuple[int, tuple[float, ...]]] = []
        refs: list[tuple[int, float]] = []
        volts: list[float] = []
        for conn, _t, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic in RFL_TOPIC_TYPES]
        ):
            if present[conn.topic] != RFL_TOPIC_TYPES[conn.topic]:
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == JOINT_STATES_TOPIC:
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                if len(msg.position) < 2 or len(msg.velocity) < 2 or len(msg.effort) < 1:
                    raise BagError(f"{path}: a {JOINT_STATES_TOPIC} message lacks base/tip fields")
                states.append(
                    (
                        stamp,
                        (
                            msg.position[0],
                            msg.position[1],
                            msg.velocity[0],
                            msg.velocity[1],
                            msg.effort[0],
                        ),
                    )
                )
            elif conn.topic == REFERENCE_TOPIC:
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                refs.append((stamp, msg.position[0]))
            elif conn.topic == VOLTAGE_TOPIC:
                volts.append(float(msg.data))
    except BagError:
        raise
    except Exception as exc:  # a damaged chunk or message: rosbags raises many types
        raise _damaged(path, exc) from exc
    finally:
        reader.close()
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
        t_s=(stamps - stamps[0]) / 1e9,
        theta_deg=data[:, 0] * DEG_PER_RAD,
        alpha_deg=data[:, 1] * DEG_PER_RAD,
        theta_rate_deg_s=data[:, 2] * DEG_PER_RAD,
        alpha_rate_deg_s=data[:, 3] * DEG_PER_RAD,
        u_prev_v=data[:, 4],
        command_v=command,
        ref_deg=ref,
        meta={"source": str(path), "first_stamp_ns": int(stamps[0])},
    )


def repair_bag(path: str | Path, out: str | Path) -> tuple[Path, dict[str, int]]:
    """Recover every finished chunk of a bag whose writer died before ``close()``.

    Reads the MCAP file(s) of ``path`` with mcap's stream reader (which needs no footer or
    summary) and writes the messages it recovers into a new, properly closed bag at ``out``.
    Returns the new bag and the recovered count per topic.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    if not files or not all(f.is_file() for f in files):
        raise BagError(f"{path}: no MCAP file to repair")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    recovered: list[tuple[str, int, bytes]] = []
    for file in files:
        with file.open("rb") as stream:
            try:
                for record in StreamReader(stream, skip_magic=False).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message) and record.channel_id in channels:
                        topic = channels[record.channel_id].topic
                        recovered.append((topic, record.log_time, bytes(record.data)))
            except Exception:  # noqa: BLE001 - the truncated or damaged tail (McapError,
                pass  # EOFError, struct.error, OverflowError, ...): everything before it is kept
    if not channels:
        raise BagError(f"{path}: no channel records could be recovered")
    types = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        if schema is not None:
            types[ch.topic] = schema.name.replace("/", "/msg/", 1) if "/msg/" not in schema.name else schema.name
    with BagWriter(out, types) as writer:
        for topic, t_ns, data in sorted(recovered, key=lambda r: r[1]):
            if topic in types:
                writer.write(topic, t_ns, data)
        counts = dict(writer.counts)
    return Path(out), counts
