"""Recovering the finished chunks of a bag whose writer died before ``close()``.

A writer killed by SIGKILL leaves an MCAP file without footer or summary, and no
``metadata.yaml``; :class:`~rfl_msgs_tools.bag.writer.BagWriter` finishes a chunk at least every
``chunk_interval_s``, so everything before the last interval can be recovered.
"""

from __future__ import annotations

from pathlib import Path

from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.bag.writer import BagWriter

__all__ = ["repair_bag"]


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
            types[ch.topic] = _message_type(schema.name)
    with BagWriter(out, types) as writer:
        for topic, t_ns, data in sorted(recovered, key=lambda r: r[1]):
            if topic in types:
                writer.write(topic, t_ns, data)
        counts = dict(writer.counts)
    return Path(out), counts


def _message_type(schema_name: str) -> str:
    """``sensor_msgs/msg/JointState`` from an MCAP schema name (with or without ``/msg/``)."""
    if "/msg/" in schema_name:
        return schema_name
    return schema_name.replace("/", "/msg/", 1)
