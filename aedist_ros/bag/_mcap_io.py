"""Low-level MCAP plumbing shared by the writer, the reader and the recovery tool.

* :class:`FileSink`: an unbuffered output for ``mcap.writer.Writer`` so that every record
  the writer emits (a whole chunk plus its message indexes) reaches the OS at once: after
  a SIGKILL, every completed chunk is on disk.
* :func:`enable_mcap_zstd`: lets the ``mcap`` library use ``backports.zstd`` /
  ``compression.zstd`` when the ``zstandard`` package is missing.
* :class:`McapScan`: a tolerant record-by-record scan of an MCAP file (finished or not). It
  frames each record itself, so a truncated tail or a damaged chunk costs only that part.
* :func:`write_summary_tail`: appends data end, summary and footer to a scanned file that
  has none (the repair step after a crash).
"""

from __future__ import annotations

import os
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Iterator, NamedTuple

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel, ChunkIndex, DataEnd, Footer, Header, MessageIndex, Metadata,
    MetadataIndex, Schema, Statistics, SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_RECORD_PREFIX = 9          # opcode (1) + length (8)
_FOOTER_SIZE = _RECORD_PREFIX + 20
_MESSAGE_HEADER = struct.Struct("<HIQQ")   # channel id, sequence, log time, publish time
_PREFIX = struct.Struct("<BQ")
_CHUNK_FIXED = struct.Struct("<QQQI")      # start, end, uncompressed size, crc
_KNOWN_OPCODES = {int(op) for op in Opcode}
#: Name of the MCAP Metadata record that rosbag2 writes.
ROSBAG2_METADATA_NAME = "rosbag2"


# --------------------------------------------------------------------------- compression
class _ZstdShim:
    """The two calls ``mcap`` makes on ``zstandard``, served by ``compression.zstd``."""

    def __init__(self, module: Any) -> None:
        self._module = module

    def compress(self, data: bytes) -> bytes:
        """Compress a chunk (zstd, default level)."""
        return self._module.compress(data)

    def decompress(self, data: bytes, max_output_size: int = 0) -> bytes:
        """Decompress a chunk."""
        return self._module.decompress(data)


def zstd_module() -> Any | None:
    """A module-like object with ``compress``/``decompress`` for zstd, or ``None``."""
    try:
        import zstandard  # type: ignore[import-not-found]
        return zstandard
    except ImportError:
        pass
    for name in ("compression.zstd", "backports.zstd"):
        try:
            module = __import__(name, fromlist=["compress"])
            return _ZstdShim(module)
        except ImportError:
            continue
    return None


def enable_mcap_zstd() -> bool:
    """Make ``mcap``'s writer and reader able to use zstd; ``False`` if no codec exists."""
    import mcap.stream_reader
    import mcap.writer

    module = zstd_module()
    if module is None:
        return False
    for target in (mcap.writer, mcap.stream_reader):
        if getattr(target, "zstandard", None) is None:
            target.zstandard = module
    return True


def decompress_chunk(compression: str, data: bytes, uncompressed_size: int) -> bytes:
    """Decompress chunk data; raises ``ValueError`` for an unknown or unavailable codec."""
    if compression == "":
        return data
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    if compression == "zstd":
        module = zstd_module()
        if module is None:
            raise ValueError("zstd chunk but no zstd codec is installed (install 'zstandard' "
                             "or 'backports.zstd')")
        return module.decompress(data, uncompressed_size)
    raise ValueError(f"unknown chunk compression {compression!r}; known: '', 'lz4', 'zstd'")


# --------------------------------------------------------------------------- output sink
class FileSink:
    """Unbuffered binary file for ``mcap.writer.Writer`` (each ``write`` is one syscall).

    ``mcap.writer.Writer`` buffers a chunk in memory and hands it over in one ``write``
    when the chunk is complete, so this sink puts completed chunks on disk immediately.
    """

    def __init__(self, path: Path) -> None:
        from .metadata import FILE_MODE
        # O_EXCL: never overwrites a file; FILE_MODE under the umask, as rosbag2's files
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        """Write all of ``data``."""
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
            self._pos += written
        return len(data)

    def tell(self) -> int:
        """Bytes written so far (the file size)."""
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here; present for the stream interface."""

    def fsync(self) -> None:
        """Ask the OS to put the written bytes on the storage device."""
        os.fsync(self._fd)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


# --------------------------------------------------------------------------- scanning
class RawMessage(NamedTuple):
    """A message record as stored: channel id, sequence, times (ns) and CDR bytes."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class ScannedChunk:
    """Where a chunk lies and what it held (for chunk indexes when repairing)."""

    offset: int
    length: int
    message_start_time: int
    message_end_time: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    channel_counts: dict[int, int] = field(default_factory=dict)
    message_index_offsets: dict[int, int] = field(default_factory=dict)
    message_index_length: int = 0
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    ok: bool = True

    @property
    def end(self) -> int:
        """File offset just past the chunk record."""
        return self.offset + self.length

    def indexes_complete(self) -> bool:
        """Whether a message index record follows for every channel the chunk holds."""
        return set(self.channel_counts) <= set(self.message_index_offsets)


@dataclass
class McapScan:
    """Scan one MCAP file record by record, tolerating damage.

    Iterate :meth:`messages` (or call :meth:`run`) once; afterwards the attributes describe
    the file. ``valid_end`` is the offset just past the last complete data record (where a
    repair would cut); ``finished`` says the file has a footer and closing magic;
    ``truncated`` says the data ended inside a record (or in unreadable bytes).
    """

    path: Path
    collect_index: bool = False
    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ScannedChunk] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    channel_counts: dict[int, int] = field(default_factory=lambda: defaultdict(int))
    message_count: int = 0
    message_start_time: int = 0
    message_end_time: int = 0
    messages_skipped: int = 0
    unchunked_messages: int = 0
    file_size: int = 0
    valid_end: int = 0
    data_end_seen: bool = False
    finished: bool = False
    truncated: bool = False
    valid_magic: bool = False
    errors: list[str] = field(default_factory=list)

    # ----------------------------------------------------------------- public
    def run(self) -> "McapScan":
        """Scan the whole file without keeping the messages."""
        for _ in self.messages():
            pass
        return self

    def messages(self) -> Iterator[RawMessage]:
        """Yield every readable message in file order, recording what could not be read."""
        with open(self.path, "rb") as handle:
            self.file_size = os.fstat(handle.fileno()).st_size
            self.finished = self._has_footer(handle)
            handle.seek(0)
            if handle.read(len(MAGIC)) != MAGIC:
                self.errors.append(f"{self.path.name}: not an MCAP file (bad magic)")
                self.truncated = True
                return
            self.valid_magic = True
            self.valid_end = len(MAGIC)
            yield from self._records(handle)

    # ----------------------------------------------------------------- helpers
    def _has_footer(self, handle: Any) -> bool:
        if self.file_size < len(MAGIC) * 2 + _FOOTER_SIZE:
            return False
        handle.seek(self.file_size - _FOOTER_SIZE - len(MAGIC))
        tail = handle.read(_FOOTER_SIZE + len(MAGIC))
        return tail[-len(MAGIC):] == MAGIC and tail[0] == Opcode.FOOTER

    def _fail(self, offset: int, why: str) -> None:
        self.truncated = True
        self.errors.append(f"{self.path.name}: {why} at byte {offset} "
                           f"({self.file_size - offset} trailing bytes unreadable)")

    def _records(self, handle: Any) -> Iterator[RawMessage]:
        while True:
            offset = handle.tell()
            prefix = handle.read(_RECORD_PREFIX)
            if not prefix:
                return  # clean end of data without data end / footer (a crash)
            if len(prefix) < _RECORD_PREFIX:
                self._fail(offset, "incomplete record header")
                return
            opcode, length = _PREFIX.unpack(prefix)
            if opcode not in _KNOWN_OPCODES and opcode < 0x80:
                self._fail(offset, f"unknown record opcode 0x{opcode:02x}")
                return
            if offset + _RECORD_PREFIX + length > self.file_size:
                self._fail(offset, f"record {_opcode_name(opcode)} cut short")
                return
            body = handle.read(length)
            if opcode == Opcode.DATA_END:
                self.data_end_seen = True
                return
            yield from self._dispatch(opcode, body, offset)

    def _dispatch(self, opcode: int, body: bytes, offset: int) -> Iterator[RawMessage]:
        end = offset + _RECORD_PREFIX + len(body)
        try:
            if opcode == Opcode.CHUNK:
                yield from self._chunk(body, offset)
            elif opcode == Opcode.MESSAGE_INDEX:
                self._message_index(body, offset)
            elif opcode == Opcode.MESSAGE:
                self.unchunked_messages += 1
                yield self._message(body, None, 0)
            elif opcode == Opcode.METADATA:
                record = Metadata.read(_stream(body))
                if record.name == ROSBAG2_METADATA_NAME:
                    self.metadata.append(record)
                    return  # not part of valid_end: a repair writes a fresh one
                self.metadata.append(record)
            else:
                self._plain_record(opcode, body)
        except Exception as exc:  # noqa: BLE001 - any damage is reported, not raised
            self.errors.append(f"{self.path.name}: {_opcode_name(opcode)} record at byte "
                               f"{offset} unreadable: {exc}")
        self.valid_end = end

    def _plain_record(self, opcode: int, body: bytes) -> None:
        if opcode == Opcode.HEADER:
            header = Header.read(_stream(body))
            self.profile, self.library = header.profile, header.library
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(_stream(body))
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(_stream(body))
            self.channels[channel.id] = channel

    def _message(self, body: bytes | memoryview, chunk: ScannedChunk | None,
                 offset: int) -> RawMessage:
        if len(body) < _MESSAGE_HEADER.size:
            raise ValueError(f"message record of {len(body)} bytes is too short")
        cid, seq, log_time, pub_time = _MESSAGE_HEADER.unpack_from(body, 0)
        if self.message_count == 0:
            self.message_start_time = self.message_end_time = log_time
        else:
            self.message_start_time = min(self.message_start_time, log_time)
            self.message_end_time = max(self.message_end_time, log_time)
        self.message_count += 1
        self.channel_counts[cid] += 1
        if chunk is not None:
            chunk.channel_counts[cid] = chunk.channel_counts.get(cid, 0) + 1
            if self.collect_index:
                chunk.index.setdefault(cid, []).append((log_time, offset))
        return RawMessage(cid, seq, log_time, pub_time, bytes(body[_MESSAGE_HEADER.size:]))

    def _chunk(self, body: bytes, offset: int) -> Iterator[RawMessage]:
        start, end, usize, crc = _CHUNK_FIXED.unpack_from(body, 0)
        pos = _CHUNK_FIXED.size
        (clen,) = struct.unpack_from("<I", body, pos)
        compression = body[pos + 4:pos + 4 + clen].decode("utf-8")
        pos += 4 + clen
        (dsize,) = struct.unpack_from("<Q", body, pos)
        pos += 8
        chunk = ScannedChunk(offset, _RECORD_PREFIX + len(body), start, end, compression,
                             dsize, usize)
        self.chunks.append(chunk)
        try:
            if pos + dsize > len(body):
                raise ValueError("chunk data runs past the record")
            data = decompress_chunk(compression, body[pos:pos + dsize], usize)
            if len(data) != usize:
                raise ValueError(f"chunk holds {len(data)} bytes, header says {usize}")
            if crc and zlib.crc32(data) != crc:
                raise ValueError("chunk CRC mismatch")
        except Exception as exc:  # noqa: BLE001
            chunk.ok = False
            self.errors.append(f"{self.path.name}: chunk at byte {offset} skipped: {exc}")
            return
        yield from self._chunk_records(memoryview(data), chunk)

    def _chunk_records(self, data: memoryview, chunk: ScannedChunk) -> Iterator[RawMessage]:
        pos = 0
        while pos < len(data):
            if pos + _RECORD_PREFIX > len(data):
                raise ValueError(f"chunk at byte {chunk.offset}: incomplete inner record")
            opcode, length = _PREFIX.unpack_from(data, pos)
            body = data[pos + _RECORD_PREFIX:pos + _RECORD_PREFIX + length]
            if len(body) < length:
                raise ValueError(f"chunk at byte {chunk.offset}: inner record cut short")
            if opcode == Opcode.MESSAGE:
                yield self._message(body, chunk, pos)
            else:
                self._plain_record(opcode, bytes(body))
            pos += _RECORD_PREFIX + length

    def _message_index(self, body: bytes, offset: int) -> None:
        index = MessageIndex.read(_stream(body))
        if not self.chunks:
            return
        chunk = self.chunks[-1]
        chunk.message_index_offsets[index.channel_id] = offset
        chunk.message_index_length += _RECORD_PREFIX + len(body)
        if not chunk.ok:
            self.messages_skipped += len(index.records)


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(body))


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"0x{opcode:02x}"


# --------------------------------------------------------------------------- repairing
def _message_indexes_for(chunk: ScannedChunk, start: int, builder: RecordBuilder) -> None:
    chunk.message_index_offsets = {}
    begin = builder.count
    for cid, records in chunk.index.items():
        chunk.message_index_offsets[cid] = start + builder.count
        MessageIndex(channel_id=cid, records=list(records)).write(builder)
    chunk.message_index_length = builder.count - begin


def _summary_section(scan: McapScan, summary_start: int,
                     metadata_indexes: list[MetadataIndex]) -> bytes:
    builder = RecordBuilder()
    offsets: list[SummaryOffset] = []

    def group(opcode: Opcode, records: list[Any]) -> None:
        if not records:
            return
        begin = builder.count
        for record in records:
            record.write(builder)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                     group_length=builder.count - begin))

    good_chunks = [c for c in scan.chunks if c.ok]
    group(Opcode.SCHEMA, list(scan.schemas.values()))
    group(Opcode.CHANNEL, list(scan.channels.values()))
    group(Opcode.STATISTICS, [Statistics(
        attachment_count=0, channel_count=len(scan.channels),
        channel_message_counts=dict(scan.channel_counts), chunk_count=len(good_chunks),
        message_count=scan.message_count, message_end_time=scan.message_end_time,
        message_start_time=scan.message_start_time,
        metadata_count=len(metadata_indexes), schema_count=len(scan.schemas))])
    group(Opcode.CHUNK_INDEX, [ChunkIndex(
        message_start_time=c.message_start_time, message_end_time=c.message_end_time,
        chunk_start_offset=c.offset, chunk_length=c.length,
        message_index_offsets=dict(c.message_index_offsets),
        message_index_length=c.message_index_length, compression=c.compression,
        compressed_size=c.compressed_size, uncompressed_size=c.uncompressed_size)
        for c in good_chunks])
    group(Opcode.METADATA_INDEX, metadata_indexes)
    for summary_offset in offsets:
        summary_offset.write(builder)
    return builder.end()


def write_summary_tail(scan: McapScan, rosbag2_metadata: dict[str, str] | None) -> int:
    """Cut a scanned, unfinished file after its last complete record and finish it.

    Appends (as needed) the message indexes of a final chunk that lost them, a ``rosbag2``
    Metadata record, the data end record, a summary (schemas, channels, statistics, chunk
    and metadata indexes, summary offsets), the footer and the closing magic. The scan must
    have been made with ``collect_index=True``. Returns the number of bytes dropped.
    """
    cut = scan.valid_end
    last = scan.chunks[-1] if scan.chunks else None
    # Regenerate the final chunk's message indexes only when nothing but (some of) them
    # follows it, so cutting back to the chunk end loses no other record.
    regenerate = (last is not None and last.ok and not last.indexes_complete()
                  and scan.valid_end == last.end + last.message_index_length)
    if regenerate:
        cut = last.end
    dropped = scan.file_size - cut
    builder = RecordBuilder()
    if regenerate:
        _message_indexes_for(last, cut, builder)
    metadata_indexes: list[MetadataIndex] = []
    if rosbag2_metadata is not None:
        begin = builder.count
        Metadata(name=ROSBAG2_METADATA_NAME, metadata=rosbag2_metadata).write(builder)
        metadata_indexes.append(MetadataIndex(offset=cut + begin, length=builder.count - begin,
                                              name=ROSBAG2_METADATA_NAME))
    DataEnd(data_section_crc=0).write(builder)
    body = builder.end()
    summary_start = cut + len(body)
    summary = _summary_section(scan, summary_start, metadata_indexes)
    offsets_start = summary_start + _summary_offsets_start(summary)
    crc = zlib.crc32(summary)
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start),
                     crc)
    footer = RecordBuilder()
    Footer(summary_start=summary_start, summary_offset_start=offsets_start,
           summary_crc=crc).write(footer)
    with open(scan.path, "r+b") as handle:
        handle.truncate(cut)
        handle.seek(cut)
        handle.write(body + summary + footer.end() + MAGIC)
        handle.flush()
        os.fsync(handle.fileno())
    return dropped


def _summary_offsets_start(summary: bytes) -> int:
    """Offset (within the summary) of the first summary offset record (0x0E)."""
    pos = 0
    while pos < len(summary):
        opcode, length = _PREFIX.unpack_from(summary, pos)
        if opcode == Opcode.SUMMARY_OFFSET:
            return pos
        pos += _RECORD_PREFIX + length
    return pos
