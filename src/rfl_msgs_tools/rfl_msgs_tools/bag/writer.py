"""Writing bags: :class:`BagWriter` takes CDR bytes and writes them at their log time (ns).

The MCAP file is written with mcap's writer the way rosbag2's MCAP storage plugin writes it
(docs/bags.md): profile ``ros2``, one ``ros2msg`` schema per type, one ``cdr`` channel per topic
with the metadata ``offered_qos_profiles`` and ``topic_type_hash``, the metadata record
``rosbag2`` with the bag's metadata, and a ``metadata.yaml`` beside it. Unlike rosbag2's
default, every chunk carries the CRC of its data, the data section and the summary carry
theirs, so a reader finds any flipped bit (:mod:`rfl_msgs_tools.bag.integrity`).

:func:`write_messages` serialises rosbags message objects; :func:`record_to_bag` writes a
:class:`~rfl_plant_sim.common.records.RunRecord` as the graph would record it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.bag.format import (
    COMPRESSIONS,
    RFL_TOPIC_TYPES,
    MessageDefinition,
    message_definition,
    typestore,
)
from rfl_msgs_tools.bag.metadata import (
    METADATA_RECORD,
    SERIALIZED_METADATA,
    TopicRecord,
    bag_metadata,
    dump_metadata,
    write_metadata_yaml,
)
from rfl_msgs_tools.bag.provenance import project_version, ros_distro
from rfl_msgs_tools.bag.qos import QosProfile, dump_profiles
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.common.wire import (
    DEG_PER_RAD,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_JOINT,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
)

__all__ = ["CHUNK_SIZE_BYTES", "PROVENANCE_RECORD", "BagWriter", "record_to_bag",
           "write_messages"]

#: A chunk is finished once its messages reach this size, bytes (rosbag2's MCAP default).
CHUNK_SIZE_BYTES = 1 << 20
#: Bytes of an MCAP message record besides its data (opcode, length, channel, sequence, times).
MESSAGE_RECORD_OVERHEAD = 31
#: The metadata record written when the bag opens: ``custom_data`` and ``ros_distro``, so that
#: ``rfl bag repair`` keeps the provenance of a bag whose writer was killed.
PROVENANCE_RECORD = "rfl_provenance"
#: Log-time offset of a sample's voltage after its joint state in :func:`record_to_bag`, ns.
VOLTAGE_LOG_OFFSET_NS = 1


def _library() -> str:
    """The MCAP header's library field: who wrote the file."""
    return f"rfl_msgs_tools {project_version()}; mcap-python {version('mcap')}"


class BagWriter:
    """Write a rosbag2 directory (metadata version 9, MCAP storage) from CDR bytes.

    ``__init__`` only checks its arguments; :meth:`open` creates the bag and :meth:`close`
    writes its summary, footer and metadata. Use as a context manager.

    A topic's channel is written with its first message (or at :meth:`close`), so that the QoS
    its publishers offered (:meth:`set_offered_qos`, known once they are discovered) is in the
    channel's metadata.

    Parameters
    ----------
    path
        The bag directory to create; it must not exist.
    topics
        Topic name -> message type (``sensor_msgs/msg/JointState``); any type the rosbags
        typestore knows (:func:`~rfl_msgs_tools.bag.format.message_definition`).
    compression
        ``none`` or ``zstd`` (zstd-compressed MCAP chunks, which every MCAP reader handles).
    chunk_interval_s
        Crash safety: finish the open MCAP chunk and hand it to the OS at least this often
        (wall clock, checked on every write and by :meth:`flush`). Chunks otherwise close at
        :data:`CHUNK_SIZE_BYTES` (≈ 7 s of a 500 Hz run); with an interval a writer killed by
        SIGKILL loses at most the last interval, which :func:`repair_bag` shows. None keeps
        size-only chunking (offline writers).
    held
        Hold each message until its chunk is finished (:meth:`flush`, on size, interval or
        :meth:`close`) and hand the chunk's messages to mcap's writer in one loop. The bag is
        the same and so is what a SIGKILL loses (the open chunk was in memory either way);
        mcap's per-message Python runs warm, about half the time per message of a loop that
        does other work between its messages (lock-step), and a flush takes about 7 µs a
        message at once, which a real-time loop should not pay (it writes each at once).
    custom_data
        rosbag2's ``custom_data``: string keys and values (the run's provenance,
        :func:`~rfl_msgs_tools.bag.provenance.provenance`).
    distro
        ``ros_distro``; None for :func:`~rfl_msgs_tools.bag.provenance.ros_distro`.
    offered_qos
        Topic -> offered QoS profiles, known in advance (a repaired or converted bag).
    definitions
        Topic -> the schema to write, for topics whose schema comes from another bag (a
        repaired one); the others take theirs from the typestore.
    """

    def __init__(
        self,
        path: str | Path,
        topics: dict[str, str],
        compression: str = "none",
        chunk_interval_s: float | None = None,
        *,
        held: bool = False,
        custom_data: Mapping[str, str] | None = None,
        distro: str | None = None,
        offered_qos: Mapping[str, Sequence[QosProfile]] | None = None,
        definitions: Mapping[str, MessageDefinition] | None = None,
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
        given = definitions or {}
        self.definitions = {t: given[t] if t in given else message_definition(m)
                            for t, m in topics.items()}
        self.topics = dict(topics)
        self.compression = compression
        self.chunk_interval_s = chunk_interval_s
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.ros_distro = ros_distro() if distro is None else distro
        self.offered_qos: dict[str, list[QosProfile]] = {
            t: list(offered_qos.get(t, ())) if offered_qos else [] for t in topics
        }
        self.file_name = f"{self.path.name}_0.mcap"
        self.chunks_flushed = 0
        self.counts: dict[str, int] = {t: 0 for t in topics}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self._last_flush = time.monotonic()
        self._pending_bytes = 0
        self._pending_messages = 0
        self._held: list[tuple[int, int, bytes]] | None = [] if held else None
        self._stream: BinaryIO | None = None
        self._mcap: Any = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def open(self) -> BagWriter:
        """Create the bag directory and start its MCAP file."""
        from mcap.writer import CompressionType, Writer

        self.path.mkdir(parents=True)
        self._stream = (self.path / self.file_name).open("xb")
        self._mcap = Writer(
            self._stream,
            chunk_size=2**62,  # chunks are finished here (size and interval), see write()
            compression=CompressionType.ZSTD if self.compression == "zstd"
            else CompressionType.NONE,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._mcap.start(profile="ros2", library=_library())
        self._mcap.add_metadata(PROVENANCE_RECORD,
                                {**self.custom_data, "ros_distro": self.ros_distro})
        self._stream.flush()  # the header and the provenance are on disk from the start
        return self

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Add a topic while the bag is open (a topic whose type became known late).

        Raises
        ------
        BagError
            The topic is there already, or no definition of ``msgtype`` is known.
        """
        if topic in self.topics:
            raise BagError(f"{self.path}: topic {topic} is in the bag already")
        self.definitions[topic] = message_definition(msgtype)
        self.topics[topic] = msgtype
        self.offered_qos.setdefault(topic, [])
        self.counts[topic] = 0

    def set_offered_qos(self, topic: str, profiles: Sequence[QosProfile]) -> bool:
        """Record the QoS the publishers of ``topic`` offer; before its first message only.

        Returns False (and changes nothing) when the topic's channel is already written.
        """
        if topic in self._channels:
            return False
        self.offered_qos[topic] = list(profiles)
        return True

    def has_channel(self, topic: str) -> bool:
        """Whether ``topic``'s channel (with its offered QoS) is written."""
        return topic in self._channels

    def _channel(self, topic: str) -> int:
        definition = self.definitions[topic]
        schema = self._schemas.get(definition.msgtype)
        if schema is None:
            schema = self._mcap.register_schema(
                definition.msgtype, definition.encoding, definition.text.encode()
            )
            self._schemas[definition.msgtype] = schema
        channel = self._mcap.register_channel(
            topic, "cdr", schema,
            {"offered_qos_profiles": dump_profiles(self.offered_qos[topic]),
             "topic_type_hash": definition.type_hash},
        )
        self._channels[topic] = channel
        return int(channel)

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized (CDR) message logged at ``log_time_ns``."""
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channel(topic)
        t_ns = int(log_time_ns)
        if self._held is None:
            self._mcap.add_message(channel, t_ns, data, t_ns)
        else:  # a memoryview's buffer may change before the chunk is written: its bytes
            self._held.append((channel, t_ns, data if isinstance(data, bytes) else bytes(data)))
        self.counts[topic] += 1
        if self.start_ns is None or t_ns < self.start_ns:
            self.start_ns = t_ns
        if self.end_ns is None or t_ns > self.end_ns:
            self.end_ns = t_ns
        self._pending_messages += 1
        self._pending_bytes += len(data) + MESSAGE_RECORD_OVERHEAD
        if self._pending_bytes >= CHUNK_SIZE_BYTES or (
            self.chunk_interval_s is not None
            and time.monotonic() - self._last_flush >= self.chunk_interval_s
        ):
            self.flush()

    def flush(self) -> bool:
        """Finish the open chunk (if it holds messages) and write it to the file now.

        Everything written before this call survives a SIGKILL of the writer: :func:`repair_bag`
        recovers every finished chunk. Returns True if a chunk was written.
        """
        self._last_flush = time.monotonic()
        if self._mcap is None or not self._pending_messages:
            return False
        self._hand_over()
        self._mcap.flush()  # mcap: finish the chunk, write it and flush the stream
        self._pending_messages = self._pending_bytes = 0
        self.chunks_flushed += 1
        return True

    def _hand_over(self) -> None:
        """The held messages to mcap's writer (``held``), in the order they came."""
        held = self._held
        if held:
            add = self._mcap.add_message
            for channel, t_ns, data in held:
                add(channel, t_ns, data, t_ns)
            held.clear()

    @property
    def is_open(self) -> bool:
        """True between open() and close()."""
        return self._mcap is not None

    def metadata(self) -> dict[str, Any]:
        """The bag's metadata document as it stands (rosbag2 version 9)."""
        topics = [
            TopicRecord(t, self.topics[t], self.definitions[t].type_hash, self.offered_qos[t],
                        self.counts[t])
            for t in self.topics
        ]
        return bag_metadata(
            file_name=self.file_name, topics=topics, start_ns=self.start_ns or 0,
            end_ns=self.end_ns or 0, ros_distro=self.ros_distro, custom_data=self.custom_data,
        )

    def close(self) -> None:
        """Finish the bag (summary, footer, metadata.yaml). Safe to call twice."""
        if self._mcap is None:
            return
        for topic in self.topics:
            if topic not in self._channels:
                self._channel(topic)  # a topic without messages is listed all the same
        document = self.metadata()
        self._hand_over()
        self._mcap.flush()
        self._mcap.add_metadata(METADATA_RECORD, {SERIALIZED_METADATA: dump_metadata(document)})
        self._mcap.finish()
        assert self._stream is not None
        self._stream.close()
        self._mcap = self._stream = None
        write_metadata_yaml(self.path, document)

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
    """Serialise rosbags message objects ``(topic, log_time_ns, msg)`` into a new bag."""
    store = typestore()
    topics = topics or {t: RFL_TOPIC_TYPES[t] for t in {m[0] for m in messages}}
    with BagWriter(path, topics, compression) as writer:
        for topic, t_ns, msg in messages:
            writer.write(topic, t_ns, store.serialize_cdr(msg, topics[topic]))
    return Path(path)


def record_to_bag(record: RunRecord, path: str | Path, compression: str = "none") -> Path:
    """Write a run as the graph would record it: joint_states, voltage and (if any) reference.

    Each message is logged at its sample time (the voltage 1 ns later); ``/rfl/voltage`` carries
    ``command_v``.
    """
    store = typestore()
    JointState = store.types["sensor_msgs/msg/JointState"]
    Float64 = store.types["std_msgs/msg/Float64"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    topics = {t: RFL_TOPIC_TYPES[t] for t in (JOINT_STATES_TOPIC, VOLTAGE_TOPIC)}
    has_ref = bool(np.any(np.isfinite(record.ref_deg)))
    if has_ref:
        topics[REFERENCE_TOPIC] = RFL_TOPIC_TYPES[REFERENCE_TOPIC]
    names = np.array(JOINT_NAMES)
    with BagWriter(path, topics, compression) as writer:
        for k in range(record.n_samples):
            t_ns = int(round(record.t_s[k] * NS_PER_S))
            header = Header(stamp=Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S),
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
                ref = JointState(header=header, name=[REFERENCE_JOINT],
                                 position=np.array([record.ref_deg[k] / DEG_PER_RAD]),
                                 velocity=np.zeros(0), effort=np.zeros(0))
                writer.write(REFERENCE_TOPIC, t_ns,
                             store.serialize_cdr(ref, RFL_TOPIC_TYPES[REFERENCE_TOPIC]))
            writer.write(VOLTAGE_TOPIC, t_ns + VOLTAGE_LOG_OFFSET_NS,
                         store.serialize_cdr(Float64(data=float(record.command_v[k])),
                                             RFL_TOPIC_TYPES[VOLTAGE_TOPIC]))
    return Path(path)
