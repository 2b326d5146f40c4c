"""Writing bags: :class:`BagWriter` takes CDR bytes and writes them at their log time (ns).

:func:`write_messages` serialises rosbags message objects; :func:`record_to_bag` writes a
:class:`~rfl_plant_sim.common.records.RunRecord` as the graph would record it.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.bag.format import COMPRESSIONS, RFL_TOPIC_TYPES, typestore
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

__all__ = ["BagWriter", "record_to_bag", "write_messages"]

#: rosbag2 metadata version the writer produces.
BAG_VERSION = 9
#: Log-time offset of a sample's voltage after its joint state in :func:`record_to_bag`, ns.
VOLTAGE_LOG_OFFSET_NS = 1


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
        writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if self.compression == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        store = typestore()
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
