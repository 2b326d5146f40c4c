"""Checking an MCAP file byte for byte: chunk CRCs, message indexes, data section, summary.

:class:`~rfl_msgs_tools.bag.writer.BagWriter` stores a CRC-32 of every chunk's data, of the
whole data section and of the summary (docs/bags.md, Integrity). :func:`check_file` verifies
them all and names what fails:

- a chunk whose data fails its CRC (or does not decompress, or whose record disagrees with its
  chunk index), by number, byte offset and log-time range;
- a chunk whose message index disagrees with the chunk's messages;
- a summary (schemas, channels, statistics, chunk indexes) that fails its CRC;
- a data section that fails its CRC although every chunk and index checks out (the header or a
  metadata record changed).

A file without footer (a killed writer) or whose summary fails is scanned for chunks instead
(:func:`scan_chunks`): every chunk found is checked by its own CRC. A chunk with CRC 0 (a file
by a writer that stores none, such as rosbag2's default) cannot be verified and counts as
*unverified*, not as damaged. mcap's own record parsers do the decoding; this module only walks
the record framing (opcode, length) so that it can say where a problem is.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rfl_msgs_tools.bag.errors import CorruptRecordError

__all__ = [
    "MCAP_MAGIC",
    "ChunkCheck",
    "ChunkData",
    "FileCheck",
    "check_file",
    "damage_line",
    "describe_chunk",
    "mapped",
    "read_chunk",
    "scan_chunks",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Record framing: opcode (1 byte) and length (8 bytes, little endian).
RECORD_HEAD = 9
#: Footer record (opcode, length, summary start, summary offset start, summary CRC) + magic.
FOOTER_BYTES = RECORD_HEAD + 20 + len(MCAP_MAGIC)
#: Opcodes (mcap.opcode.Opcode).
OP_FOOTER, OP_CHUNK, OP_MESSAGE_INDEX, OP_DATA_END = 0x02, 0x06, 0x07, 0x0F
#: A chunk record's fixed fields after the framing: start, end, size (8 each), CRC, name length.
CHUNK_FIXED = 8 + 8 + 8 + 4 + 4
#: The chunk compressions MCAP defines.
CHUNK_COMPRESSIONS = ("", "zstd", "lz4")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQII")


@dataclass(frozen=True)
class ChunkData:
    """One chunk record read from a file: its place, times and decompressed records."""

    offset: int
    record_length: int
    start_ns: int
    end_ns: int
    crc: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    records: bytes

    @property
    def end_offset(self) -> int:
        """The byte after the record."""
        return self.offset + self.record_length

    @property
    def verified(self) -> bool:
        """Whether the chunk carries a CRC (and, having been read, matched it)."""
        return self.crc != 0


@dataclass(frozen=True)
class ChunkCheck:
    """The verdict on one chunk.

    Attributes
    ----------
    number
        1-based position among the file's chunks (in file order).
    offset
        Byte offset of the chunk record.
    start_ns, end_ns
        Log times of its first and last message, ns.
    problem
        None when it checks out, else what is wrong (one phrase).
    verified
        Whether its data was checked against a CRC (False: the file stores none).
    """

    number: int
    offset: int
    start_ns: int
    end_ns: int
    problem: str | None = None
    verified: bool = True


@dataclass
class FileCheck:
    """The verdict on one MCAP file: per chunk, and for the file as a whole."""

    path: Path
    size: int
    closed: bool = False
    summary_crc: str = "none"
    data_crc: str = "none"
    chunks: list[ChunkCheck] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Nothing failed (unverified chunks are not failures)."""
        return not self.problems and all(c.problem is None for c in self.chunks)

    @property
    def damaged_chunks(self) -> list[ChunkCheck]:
        """The chunks with a problem."""
        return [c for c in self.chunks if c.problem is not None]

    @property
    def start_ns(self) -> int | None:
        """The earliest chunk's first log time, ns."""
        return min((c.start_ns for c in self.chunks), default=None)


def _u64(data: bytes, at: int) -> int:
    return int(_U64.unpack_from(data, at)[0])


def read_chunk(data: bytes, offset: int, limit: int | None = None) -> ChunkData:
    """The chunk record at ``offset``, decompressed and checked against its CRC.

    Raises
    ------
    CorruptRecordError
        No well-formed chunk there, or its data does not decompress, has the wrong size or
        fails its CRC (the message says which).
    """
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    end = len(data) if limit is None else limit
    if offset + RECORD_HEAD + CHUNK_FIXED > end or data[offset] != OP_CHUNK:
        raise CorruptRecordError("no chunk record")
    length = _u64(data, offset + 1)
    body = offset + RECORD_HEAD
    if length < CHUNK_FIXED + 8 or body + length > end:
        raise CorruptRecordError("chunk length out of the file")
    start, stop, size, crc, name_len = _CHUNK_HEAD.unpack_from(data, body)
    if name_len > 4 or body + CHUNK_FIXED + name_len + 8 > end:
        raise CorruptRecordError("bad compression field")
    compression = bytes(data[body + CHUNK_FIXED:body + CHUNK_FIXED + name_len]).decode(
        "ascii", "replace")
    if compression not in CHUNK_COMPRESSIONS:
        raise CorruptRecordError(f"unknown compression {compression!r}")
    packed = _u64(data, body + CHUNK_FIXED + name_len)
    if CHUNK_FIXED + name_len + 8 + packed != length or stop < start:
        raise CorruptRecordError("chunk fields disagree with its length")
    payload = bytes(data[body + CHUNK_FIXED + name_len + 8:body + length])
    chunk = Chunk(compression=compression, data=payload, message_end_time=stop,
                  message_start_time=start, uncompressed_crc=crc, uncompressed_size=size)
    try:
        stream, n = get_chunk_data_stream(chunk, validate_crc=False)
        raw = stream.read(n) if n else b""
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own error types
        raise CorruptRecordError(f"data does not decompress ({type(exc).__name__})") from exc
    if len(raw) != size:
        raise CorruptRecordError(f"data is {len(raw)} bytes, its record says {size}")
    if crc and zlib.crc32(raw) != crc:
        raise CorruptRecordError("data fails its CRC")
    if not crc:
        _records(raw)  # without a CRC, at least every record inside must frame exactly
    return ChunkData(offset, RECORD_HEAD + length, start, stop, crc, compression, packed, size,
                     raw)


def _records(raw: bytes) -> list[tuple[int, int, int]]:
    """``(opcode, body offset, body length)`` of every record in decompressed chunk data.

    Raises
    ------
    CorruptRecordError
        A record runs past the end of the data.
    """
    out = []
    at = 0
    while at < len(raw):
        if at + RECORD_HEAD > len(raw):
            raise CorruptRecordError("a record in the chunk is cut")
        opcode, length = raw[at], _u64(raw, at + 1)
        if at + RECORD_HEAD + length > len(raw):
            raise CorruptRecordError("a record in the chunk runs past its end")
        out.append((opcode, at + RECORD_HEAD, length))
        at += RECORD_HEAD + length
    return out


def chunk_records(chunk: ChunkData) -> list[Any]:
    """The schema, channel and message records of a chunk (mcap's record types)."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    return breakup_chunk(Chunk(compression="", data=chunk.records,
                               message_end_time=chunk.end_ns,
                               message_start_time=chunk.start_ns, uncompressed_crc=0,
                               uncompressed_size=chunk.uncompressed_size))


def expected_message_index(chunk: ChunkData) -> dict[int, list[tuple[int, int]]]:
    """Channel id -> ``[(log_time, offset in the chunk data)]``: the chunk's message index."""
    index: dict[int, list[tuple[int, int]]] = {}
    for opcode, body, _length in _records(chunk.records):
        if opcode == 0x05:  # Message: channel id (2), sequence (4), log time (8), ...
            channel = int.from_bytes(chunk.records[body:body + 2], "little")
            log_time = _u64(chunk.records, body + 6)
            index.setdefault(channel, []).append((log_time, body - RECORD_HEAD))
    return index


def _read_message_indexes(data: bytes, at: int, end: int) -> dict[int, list[tuple[int, int]]]:
    """The message index records in ``data[at:end]``.

    Raises
    ------
    CorruptRecordError
        Something other than well-formed message index records is there.
    """
    found: dict[int, list[tuple[int, int]]] = {}
    while at < end:
        if data[at] != OP_MESSAGE_INDEX or at + RECORD_HEAD > end:
            raise CorruptRecordError("not a message index record")
        length = _u64(data, at + 1)
        body = at + RECORD_HEAD
        if body + length > end or length < 6:
            raise CorruptRecordError("message index runs past its place")
        channel = int.from_bytes(data[body:body + 2], "little")
        n_bytes = int.from_bytes(data[body + 2:body + 6], "little")
        if 6 + n_bytes != length or n_bytes % 16:
            raise CorruptRecordError("message index fields disagree with its length")
        pairs = struct.unpack_from(f"<{n_bytes // 8}Q", data, body + 6)
        found[channel] = list(zip(pairs[0::2], pairs[1::2]))
        at = body + length
    return found


def scan_chunks(data: bytes, start: int = len(MCAP_MAGIC), end: int | None = None
                ) -> Iterator[ChunkData]:
    """Every chunk in ``data[start:end]`` that reads and verifies, in file order.

    Finds chunks without trusting any length outside them: every byte 0x06 is a candidate
    chunk record, kept only when its fields agree with its length and its data with its CRC
    (or, for a chunk without CRC, when its records frame exactly). A verified chunk is skipped
    whole. Works on a file without footer, with a damaged summary, or with damage anywhere.
    """
    stop = len(data) if end is None else end
    at = start
    while True:
        at = data.find(OP_CHUNK.to_bytes(1, "little"), at, stop)
        if at < 0:
            return
        try:
            chunk = read_chunk(data, at, stop)
        except (CorruptRecordError, struct.error):
            at += 1
            continue
        yield chunk
        at = chunk.end_offset


def _footer(data: bytes) -> tuple[int, int, int] | None:
    """``(summary_start, summary_offset_start, summary_crc)``, or None without a footer."""
    if len(data) < len(MCAP_MAGIC) + FOOTER_BYTES or data[-len(MCAP_MAGIC):] != MCAP_MAGIC:
        return None
    at = len(data) - FOOTER_BYTES
    if data[at] != OP_FOOTER or _u64(data, at + 1) != 20:
        return None
    summary_start, offset_start, crc = struct.unpack_from("<QQI", data, at + RECORD_HEAD)
    return int(summary_start), int(offset_start), int(crc)


def _summary(path: Path) -> Any:
    """The parsed summary (mcap's) of a closed file (schemas, channels, chunk indexes, ...)."""
    from mcap.reader import SeekingReader

    with path.open("rb") as fh:
        return SeekingReader(fh).get_summary()


def _check_indexed(data: bytes, report: FileCheck, indexes: list[Any], data_end: int,
                   message_indexes: bool) -> None:
    """Check each chunk its index names: record, data and CRC, and (``message_indexes``) its
    message index against its messages.
    """
    for number, index in enumerate(sorted(indexes, key=lambda i: i.chunk_start_offset), 1):
        problem = None
        verified = True
        try:
            chunk = read_chunk(data, index.chunk_start_offset, data_end)
            verified = chunk.verified
            if (chunk.record_length, chunk.start_ns, chunk.end_ns, chunk.compression,
                    chunk.compressed_size, chunk.uncompressed_size) != (
                    index.chunk_length, index.message_start_time, index.message_end_time,
                    index.compression, index.compressed_size, index.uncompressed_size):
                problem = "its record disagrees with its chunk index"
            elif message_indexes and index.message_index_length:
                found = _read_message_indexes(
                    data, chunk.end_offset, chunk.end_offset + index.message_index_length)
                if found != expected_message_index(chunk):
                    problem = "its message index disagrees with its messages"
        except (CorruptRecordError, struct.error) as exc:
            problem = str(exc)
        report.chunks.append(ChunkCheck(number, index.chunk_start_offset,
                                        index.message_start_time, index.message_end_time,
                                        problem, verified))


def _check_scanned(data: bytes, report: FileCheck, end: int) -> None:
    """List the chunks of a file without a usable summary: those that scanning finds."""
    for number, chunk in enumerate(scan_chunks(data, len(MCAP_MAGIC), end), 1):
        report.chunks.append(ChunkCheck(number, chunk.offset, chunk.start_ns, chunk.end_ns,
                                        None, chunk.verified))


def check_file(path: str | Path) -> FileCheck:
    """Verify one MCAP file; see the module docstring.

    Returns
    -------
    FileCheck
        Per chunk its verdict; file-level problems (no footer, summary or data-section CRC).
    """
    path = Path(path)
    with mapped(path) as data:
        return _check(path, data)


@contextmanager
def mapped(path: Path) -> Iterator[Any]:
    """The file's bytes, memory-mapped (read only; ``b""`` for an empty file)."""
    with path.open("rb") as fh:
        if path.stat().st_size == 0:
            yield b""
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            yield data


def _check(path: Path, data: Any) -> FileCheck:
    """:func:`check_file` on the file's bytes."""
    report = FileCheck(path=path, size=len(data))
    if data[:len(MCAP_MAGIC)] != MCAP_MAGIC:
        report.problems.append("not an MCAP file (its first bytes are not the MCAP magic)")
        return report
    footer = _footer(data)
    summary = None
    data_end = len(data)
    if footer is None:
        report.problems.append("no footer: its writer did not close it")
    else:
        report.closed = True
        summary_start, offset_start, summary_crc = footer
        footer_at = len(data) - FOOTER_BYTES
        data_end = summary_start or footer_at
        if summary_crc:
            crc = zlib.crc32(data[summary_start:footer_at] if summary_start else b"")
            crc = zlib.crc32(struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, offset_start),
                             crc)
            report.summary_crc = "ok" if crc == summary_crc else "bad"
        if report.summary_crc == "bad":
            report.problems.append(
                f"its summary (bytes {summary_start}-{footer_at}) fails its CRC")
        elif summary_start:
            try:
                summary = _summary(path)
            except Exception as exc:  # noqa: BLE001 - mcap raises several error types
                report.problems.append(f"its summary does not parse ({type(exc).__name__})")
    if report.closed:
        _data_section_crc(data, report, data_end)
    if summary is not None and summary.chunk_indexes:
        # The message indexes are compared with their chunks only to find where a failing data
        # section is damaged: its CRC covers them (a per-message loop, the costly part).
        _check_indexed(data, report, list(summary.chunk_indexes), data_end,
                       message_indexes=report.data_crc == "bad")
    else:
        _check_scanned(data, report, data_end)
    if report.data_crc == "bad" and not report.damaged_chunks and report.summary_crc != "bad":
        report.problems.append(
            f"its data section (bytes 0-{data_end}) fails its CRC outside every chunk and "
            "message index (its header or a metadata record)")
    return report


def _data_section_crc(data: bytes, report: FileCheck, data_end: int) -> None:
    """The DataEnd record's CRC over everything before it: ``report.data_crc``."""
    at = data_end - (RECORD_HEAD + 4)
    if at < len(MCAP_MAGIC) or data[at] != OP_DATA_END or _u64(data, at + 1) != 4:
        report.problems.append(f"no data-end record before byte {data_end}")
        return
    stored = int.from_bytes(data[at + RECORD_HEAD:at + RECORD_HEAD + 4], "little")
    if not stored:
        return
    report.data_crc = "ok" if zlib.crc32(memoryview(data)[:at]) == stored else "bad"


def _seconds(ns: int) -> str:
    """A log time as ``s.nnnnnnnnn``."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f"{sec}.{nsec:09d}"


def describe_chunk(check: ChunkCheck, total: int, bag_start_ns: int | None) -> str:
    """``chunk 2 of 3 (log time A-B s, 2.1-4.2 s into the bag; byte 1048700)``."""
    where = f"log time {_seconds(check.start_ns)}-{_seconds(check.end_ns)} s"
    if bag_start_ns is not None:
        where += (f", {(check.start_ns - bag_start_ns) / 1e9:.3f}-"
                  f"{(check.end_ns - bag_start_ns) / 1e9:.3f} s into the bag")
    return f"chunk {check.number} of {total} ({where}; byte {check.offset})"


def damage_line(report: FileCheck) -> str | None:
    """One line naming what fails in ``report`` (the first damaged chunk, and how many more),
    or None when the file checks out.
    """
    damaged = report.damaged_chunks
    if damaged:
        first = damaged[0]
        line = (f"{report.path}: {describe_chunk(first, len(report.chunks), report.start_ns)}: "
                f"{first.problem}")
        if len(damaged) > 1:
            line += f" ({len(damaged) - 1} more chunks damaged)"
        return line
    if report.problems:
        return f"{report.path}: {report.problems[0]}"
    return None
