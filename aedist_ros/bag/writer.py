"""Write rosbag2-compatible MCAP bags (the layout ``ros2 bag record -s mcap`` makes, Jazzy).

A bag is a directory::

    <bag_dir>/metadata.yaml              written on close (atomically)
    <bag_dir>/<basename>_0.mcap          split files continue _1, _2, ... (max_bag_size)

Each ``.mcap`` has profile ``ros2``, one ``ros2msg`` schema per type (the text rosbag2
builds, see :mod:`aedist_ros.bag.schema`), one ``cdr`` channel per topic whose metadata is
exactly ``offered_qos_profiles`` and ``topic_type_hash``, messages with ``sequence`` 0, and,
before the summary, a Metadata record ``rosbag2`` whose ``serialized_metadata`` is the bag
metadata as rosbag2 dumps it.

Crash safety: chunks go to the OS as soon as they are complete, so after a SIGKILL the file
holds every completed chunk (at most ``chunk_size`` bytes of the newest messages are lost,
or less with ``flush_interval_s``). Run :func:`aedist_ros.bag.recover.reindex` (console
script ``reindex_bag``) to rebuild ``metadata.yaml`` and finish the file.

Nothing here imports rclpy; ``write`` takes serialized CDR bytes.
"""

from __future__ import annotations

import operator
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from mcap.writer import CompressionType, Writer

from ._mcap_io import ROSBAG2_METADATA_NAME, FileSink, enable_mcap_zstd
from .errors import BagExistsError, UnknownTopicError, WriterClosedError
from .metadata import (
    FileInfo, TopicInfo, build_metadata, serialized_metadata_text, write_metadata_file,
)
from .qos import QosProfile, dump_qos_profiles
from .schema import msg_definition, normalize_type_name
from .schema import type_hash as installed_type_hash

__all__ = ["BagWriter", "TopicStats", "DEFAULT_CHUNK_SIZE", "MIN_SPLIT_SIZE",
           "COMPRESSIONS", "mcap_file_name"]

#: rosbag2's MCAP default chunk size (libmcap's ``DefaultChunkSize``, 768 KiB).
DEFAULT_CHUNK_SIZE = 768 * 1024
#: rosbag2's smallest allowed split size for MCAP (``get_minimum_split_file_size``).
MIN_SPLIT_SIZE = 1024
#: Allowed ``compression`` values (chunk compression inside the MCAP file).
COMPRESSIONS = (None, "zstd", "lz4")
_UINT64_MAX = 2**64 - 1


def _close_chunk(writer: Writer) -> None:
    """Write the chunk in progress now (``mcap.writer.Writer.flush``, mcap >= 1.6)."""
    flush = getattr(writer, "flush", None)
    if flush is None:
        raise RuntimeError("closing a chunk early needs mcap-python >= 1.6 (Writer.flush); "
                           "upgrade mcap, or use flush_interval_s=None and do not call flush()")
    flush()


def mcap_file_name(bag_dir: Path, index: int) -> str:
    """``<basename>_<index>.mcap``, the name rosbag2 (and ``ros2 bag reindex``) expect."""
    return f"{bag_dir.name}_{index}.mcap"


def _library_string() -> str:
    try:
        from importlib.metadata import version
        mcap_version = version("mcap")
    except Exception:  # noqa: BLE001 - only informational
        mcap_version = "unknown"
    try:
        from aedist_ros import __version__ as own_version
    except Exception:  # noqa: BLE001
        own_version = "unknown"
    return f"aedist_ros.bag {own_version} (mcap-python {mcap_version})"


@dataclass
class TopicStats:
    """What the writer knows about one topic (a snapshot; times in ns, ``None`` if empty)."""

    name: str
    type_name: str
    serialization_format: str
    type_hash: str
    offered_qos_profiles: list[QosProfile]
    message_count: int = 0
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None


_NO_TIME = 2**64  # "no message yet" sentinel for minimum times (above any valid time)


class _Topic:
    """A registered topic: its description and running counts (hot path: plain slots)."""

    __slots__ = ("name", "type_name", "serialization_format", "type_hash", "qos",
                 "definition", "count", "first", "last")

    def __init__(self, name: str, type_name: str, serialization_format: str, type_hash: str,
                 qos: list[QosProfile], definition: str) -> None:
        self.name, self.type_name = name, type_name
        self.serialization_format, self.type_hash = serialization_format, type_hash
        self.qos, self.definition = qos, definition
        self.count, self.first, self.last = 0, _NO_TIME, -1

    def snapshot(self) -> TopicStats:
        """A :class:`TopicStats` copy."""
        return TopicStats(self.name, self.type_name, self.serialization_format,
                          self.type_hash, list(self.qos), self.count,
                          None if self.count == 0 else self.first,
                          None if self.count == 0 else self.last)

    def info(self) -> TopicInfo:
        """The ``metadata.yaml`` entry."""
        return TopicInfo(self.name, self.type_name, self.serialization_format,
                         list(self.qos), self.type_hash, self.count)


@dataclass
class _File:
    """One open ``.mcap`` of the bag and its running counts."""

    name: str
    sink: FileSink
    writer: Writer
    schema_ids: dict[str, int] = field(default_factory=dict)
    count: int = 0
    start: int = _NO_TIME
    end: int = -1

    def info(self) -> FileInfo:
        """The ``files`` entry of ``metadata.yaml``."""
        if self.count == 0:
            return FileInfo(self.name)
        return FileInfo(self.name, self.start, self.end - self.start, self.count)


def _check_time(value: object, what: str) -> int:
    if isinstance(value, bool):
        raise TypeError(f"{what} must be an int of nanoseconds, got bool")
    try:
        ns = operator.index(value)
    except TypeError:
        raise TypeError(f"{what} must be an int of nanoseconds, got "
                        f"{type(value).__name__}") from None
    if not 0 <= ns <= _UINT64_MAX:
        raise ValueError(f"{what} must be in [0, 2**64-1] ns, got {ns}")
    return ns


def _prepare_dir(bag_dir: Path) -> None:
    """Use ``bag_dir`` only if it is an empty directory or absent (then it is created):
    anything else (a file, a non-empty directory, a dangling link) is refused."""
    if bag_dir.is_symlink() and not bag_dir.exists():
        raise BagExistsError(f"bag path {str(bag_dir)!r} is a link to nothing; pass a new "
                             "directory path (it will be created)")
    if bag_dir.exists():
        if not bag_dir.is_dir():
            raise BagExistsError(f"bag path {str(bag_dir)!r} exists and is not a directory; "
                                 "pass a new directory path (it will be created)")
        if any(bag_dir.iterdir()):
            raise BagExistsError(f"bag directory {str(bag_dir)!r} already exists and is not "
                                 "empty; refusing to overwrite. Pass a new (or empty) "
                                 "directory, or remove the old bag first")
        return
    try:
        bag_dir.mkdir(parents=True)
    except FileExistsError:   # created by someone else since the check above
        raise BagExistsError(f"bag path {str(bag_dir)!r} appeared while the bag was being "
                             "created; refusing to use it") from None


class BagWriter:
    """Write a rosbag2 (Jazzy, MCAP, metadata v9) bag directory.

    Use as a context manager (``close`` runs on exit, also after an exception, so what was
    written stays a valid bag)::

        with BagWriter("runs/bag1") as bag:
            bag.add_topic("/scores", "std_msgs/msg/Float64MultiArray", [QosProfile()])
            bag.write("/scores", cdr_bytes, log_time_ns)

    Args:
        bag_dir: directory to create; it must not exist or be empty. Files are named
            ``<basename(bag_dir)>_<N>.mcap``.
        chunk_size: bytes of uncompressed records per MCAP chunk (rosbag2's default
            768 KiB). Smaller chunks lose less on a crash, larger ones compress better.
        compression: chunk compression, ``None`` (rosbag2's default), ``'zstd'`` or
            ``'lz4'``.
        max_bag_size: split to a new ``.mcap`` once the current one reaches this many bytes
            (0 = never; else >= 1024, rosbag2's minimum). Splits happen at chunk boundaries.
        flush_interval_s: if set, close the current chunk at the next ``write`` once this
            many seconds passed since the last chunk went to disk (bounds crash loss in time
            for slow topics). ``None``: chunks close only when full.
        custom_data: ``custom_data`` mapping (str -> str) stored in the metadata.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str | None = None, max_bag_size: int = 0,
                 flush_interval_s: float | None = None,
                 custom_data: dict[str, str] | None = None) -> None:
        self._compression = self._check_compression(compression)
        self._chunk_size = self._check_positive_int(chunk_size, "chunk_size", 1)
        self._max_bag_size = self._check_split(max_bag_size)
        self._flush_interval = self._check_interval(flush_interval_s)
        self._custom_data = self._check_custom_data(custom_data)
        _prepare_dir(Path(bag_dir).absolute())
        self._dir = Path(bag_dir).resolve()
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._routes: dict[str, tuple[int, _Topic]] = {}  # topic -> (channel id, topic)
        self._done_files: list[FileInfo] = []
        self._closed = False
        self._library = _library_string()
        self._after_write_checks = bool(self._max_bag_size or self._flush_interval)
        self._file = self._open_file(0)
        self._last_flush = time.monotonic()

    # ------------------------------------------------------------------ validation
    @staticmethod
    def _check_compression(compression: str | None) -> CompressionType:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r} is not supported; allowed: "
                             f"{list(COMPRESSIONS)}")
        if compression == "zstd":
            if not enable_mcap_zstd():
                raise ValueError("compression='zstd' needs a zstd codec: install 'zstandard' "
                                 "(or 'backports.zstd'), or use compression='lz4' or None")
            return CompressionType.ZSTD
        if compression == "lz4":
            try:
                import lz4.frame  # noqa: F401
            except ImportError:
                raise ValueError("compression='lz4' needs the 'lz4' package; install it or "
                                 "use compression=None") from None
            return CompressionType.LZ4
        return CompressionType.NONE

    @staticmethod
    def _check_positive_int(value: object, what: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{what} must be an int, got {type(value).__name__}")
        if value < minimum:
            raise ValueError(f"{what} must be >= {minimum}, got {value}")
        return value

    @classmethod
    def _check_split(cls, max_bag_size: object) -> int:
        value = cls._check_positive_int(max_bag_size, "max_bag_size", 0)
        if 0 < value < MIN_SPLIT_SIZE:
            raise ValueError(f"max_bag_size must be 0 (no split) or >= {MIN_SPLIT_SIZE} "
                             f"bytes, got {value}")
        return value

    @staticmethod
    def _check_interval(value: float | None) -> float | None:
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
            raise ValueError(f"flush_interval_s must be None or a number > 0, got {value!r}")
        return float(value)

    @staticmethod
    def _check_custom_data(data: dict[str, str] | None) -> dict[str, str]:
        if data is None:
            return {}
        if not isinstance(data, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise TypeError("custom_data must be a dict of str -> str")
        return dict(data)

    # ------------------------------------------------------------------ properties
    @property
    def bag_dir(self) -> Path:
        """The bag directory (absolute)."""
        return self._dir

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics and files."""
        with self._lock:
            return sum(t.count for t in self._topics.values())

    @property
    def file_paths(self) -> list[Path]:
        """The ``.mcap`` files of the bag so far (the current one last)."""
        with self._lock:
            names = [f.path for f in self._done_files]
            if not self._closed:
                names.append(self._file.name)
            return [self._dir / n for n in names]

    def topics(self) -> dict[str, TopicStats]:
        """Per-topic counts and first/last log times (copies)."""
        with self._lock:
            return {name: t.snapshot() for name, t in self._topics.items()}

    # ------------------------------------------------------------------ files
    def _open_file(self, index: int) -> _File:
        name = mcap_file_name(self._dir, index)
        sink = FileSink(self._dir / name)
        writer = Writer(sink, chunk_size=self._chunk_size, compression=self._compression)
        writer.start(profile="ros2", library=self._library)
        handle = _File(name, sink, writer)
        self._routes = {}
        for topic in self._topics.values():
            self._register(handle, topic)
        return handle

    def _register(self, handle: _File, topic: _Topic) -> None:
        """Add the topic's schema (once per type) and channel to an open file."""
        schema_id = handle.schema_ids.get(topic.type_name)
        if schema_id is None:
            schema_id = handle.writer.register_schema(
                name=topic.type_name, encoding="ros2msg", data=topic.definition.encode("utf-8"))
            handle.schema_ids[topic.type_name] = schema_id
        metadata = {"offered_qos_profiles": dump_qos_profiles(topic.qos),
                    "topic_type_hash": topic.type_hash}
        channel_id = handle.writer.register_channel(
            topic=topic.name, message_encoding=topic.serialization_format,
            schema_id=schema_id, metadata=metadata)
        self._routes[topic.name] = (channel_id, topic)

    def _metadata(self, files: list[FileInfo]) -> dict:
        topics = [t.info() for t in self._topics.values()]
        return build_metadata(topics, files, custom_data=self._custom_data or None)

    def _finish_file(self) -> None:
        handle = self._file
        files = self._done_files + [handle.info()]
        text = serialized_metadata_text(self._metadata(files))
        if hasattr(handle.writer, "flush"):  # last chunk first: the rosbag2 record ends data
            handle.writer.flush()
        handle.writer.add_metadata(ROSBAG2_METADATA_NAME, {"serialized_metadata": text})
        handle.writer.finish()
        handle.sink.fsync()
        handle.sink.close()
        self._done_files.append(handle.info())

    def _split(self) -> None:
        self._finish_file()
        self._file = self._open_file(len(self._done_files))

    # ------------------------------------------------------------------ API
    def _ensure_open(self, action: str) -> None:
        if self._closed:
            raise WriterClosedError(f"cannot {action}: the BagWriter for {str(self._dir)!r} is "
                                    "closed; open a new BagWriter on a new directory")

    def add_topic(self, name: str, type_name: str, qos_profiles: Iterable[QosProfile] = (),
                  serialization_format: str = "cdr", *, type_hash: str | None = None,
                  message_definition: str | None = None) -> None:
        """Register a topic (schema + channel) before writing to it.

        Args:
            name: fully qualified topic name (starts with ``/``).
            type_name: ``pkg/msg/Type`` (``pkg/Type`` is normalised to that).
            qos_profiles: the publishers' offered QoS (:class:`QosProfile`), recorded in the
                channel metadata and ``metadata.yaml``.
            serialization_format: only ``'cdr'`` (what rosbag2 and rclpy use).
            type_hash: RIHS01 hash to record instead of the installed ``.json``'s
                (e.g. the hash the graph reported); ``''`` records "unknown".
            message_definition: full ``ros2msg`` text to use instead of looking up the
                installed ``.msg`` files (for types that are not installed here).

        Registering the same topic again with the same type is a no-op (like rosbag2);
        with another type it is an error. A topic whose type is already in the bag reuses
        that type's schema (one schema per type); an explicit ``message_definition`` that
        differs from it is an error.

        Raises:
            ValueError: bad name/type/format, or the topic exists with another type.
            MessageDefinitionNotFoundError: the type's ``.msg`` files are not installed.
            WriterClosedError: the writer is closed.
        """
        full_type = self._check_topic_args(name, type_name, serialization_format)
        profiles = self._check_profiles(qos_profiles)
        with self._lock:
            self._ensure_open("add a topic")
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type_name != full_type:
                    raise ValueError(f"topic {name!r} is already registered with type "
                                     f"{existing.type_name!r}, not {full_type!r}")
                return
            definition = self._definition_for(full_type, message_definition)
            hash_ = installed_type_hash(full_type) if type_hash is None else type_hash
            if not isinstance(hash_, str):
                raise TypeError("type_hash must be a str (e.g. 'RIHS01_...') or None")
            topic = _Topic(name, full_type, serialization_format, hash_, profiles, definition)
            self._topics[name] = topic
            self._register(self._file, topic)

    @staticmethod
    def _check_topic_args(name: str, type_name: str, serialization_format: str) -> str:
        if not isinstance(name, str) or not name.startswith("/") or len(name) < 2 \
                or any(c.isspace() for c in name):
            raise ValueError(f"topic name {name!r} is not valid: expected a fully qualified "
                             "ROS name such as '/aedist/score' (starts with '/', no spaces)")
        package, namespace, short = normalize_type_name(type_name)
        if serialization_format != "cdr":
            raise ValueError(f"serialization_format {serialization_format!r} is not supported; "
                             "allowed: 'cdr'")
        return f"{package}/{namespace}/{short}"

    @staticmethod
    def _check_profiles(qos_profiles: Iterable[QosProfile]) -> list[QosProfile]:
        if isinstance(qos_profiles, (QosProfile, str, bytes)):
            raise TypeError("qos_profiles must be a list of QosProfile (one per publisher), "
                            f"got a single {type(qos_profiles).__name__}")
        profiles = list(qos_profiles)
        for profile in profiles:
            if not isinstance(profile, QosProfile):
                raise TypeError("qos_profiles must contain QosProfile instances, got "
                                f"{type(profile).__name__}")
        return profiles

    def _definition_for(self, full_type: str, message_definition: str | None) -> str:
        """The schema text: the type's registered one, the given one, or the installed one."""
        if message_definition is not None and not isinstance(message_definition, str):
            raise TypeError("message_definition must be the ros2msg text (str) or None")
        for other in self._topics.values():
            if other.type_name == full_type:
                if message_definition is not None and message_definition != other.definition:
                    raise ValueError(f"type {full_type!r} is already registered (topic "
                                     f"{other.name!r}) with a different definition; "
                                     "a bag holds one schema per type")
                return other.definition
        if message_definition is None:
            return msg_definition(full_type)
        return message_definition

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; thread-safe.

        Args:
            topic: a topic registered with :meth:`add_topic`.
            data: the serialized message exactly as received (``bytes``-like).
            log_time_ns: receive time, ns since the epoch (MCAP ``log_time``).
            publish_time_ns: send time in ns (MCAP ``publish_time``); defaults to
                ``log_time_ns``.

        Raises:
            UnknownTopicError: the topic was never registered.
            TypeError: ``data`` is not bytes-like, or a time is not an int.
            ValueError: a time is negative or beyond 2**64-1.
            WriterClosedError: the writer is closed.
        """
        if type(data) is not bytes and not isinstance(data, (bytearray, memoryview)):
            raise TypeError(f"data must be the serialized message as bytes, bytearray or "
                            f"memoryview, got {type(data).__name__} (serialize it first, e.g. "
                            "rclpy.serialization.serialize_message)")
        # Fast path for plain ints; anything else goes through the full check.
        if type(log_time_ns) is not int or not 0 <= log_time_ns <= _UINT64_MAX:
            log_time_ns = _check_time(log_time_ns, "log_time_ns")
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        elif type(publish_time_ns) is not int or not 0 <= publish_time_ns <= _UINT64_MAX:
            publish_time_ns = _check_time(publish_time_ns, "publish_time_ns")
        with self._lock:  # the bookkeeping below is inlined: this is the recorder's hot path
            route = self._routes.get(topic)
            if route is None:
                self._unroutable(topic)
            handle = self._file
            handle.writer.add_message(route[0], log_time_ns, data, publish_time_ns, 0)
            entry = route[1]
            entry.count += 1
            if log_time_ns < entry.first:
                entry.first = log_time_ns
            if log_time_ns > entry.last:
                entry.last = log_time_ns
            handle.count += 1
            if log_time_ns < handle.start:
                handle.start = log_time_ns
            if log_time_ns > handle.end:
                handle.end = log_time_ns
            if self._after_write_checks:
                self._after_write(handle)

    def _unroutable(self, topic: str) -> None:
        """Raise the right error for a write that has no channel."""
        self._ensure_open("write")
        raise UnknownTopicError(f"topic {topic!r} is not registered; call add_topic() first. "
                                f"Registered: {sorted(self._topics) or 'none'}")

    def _after_write(self, handle: _File) -> None:
        if self._flush_interval is not None:
            now = time.monotonic()
            if now - self._last_flush >= self._flush_interval:
                _close_chunk(handle.writer)
                self._last_flush = now
        if self._max_bag_size and handle.sink.tell() >= self._max_bag_size:
            self._split()

    def flush(self, fsync: bool = False) -> None:
        """Close the chunk in progress and hand it to the OS (``fsync``: also to the disk)."""
        with self._lock:
            self._ensure_open("flush")
            _close_chunk(self._file.writer)
            self._last_flush = time.monotonic()
            if fsync:
                self._file.sink.fsync()

    def close(self) -> Path:
        """Finish the MCAP file(s) (summary, footer) then write ``metadata.yaml`` atomically.

        Idempotent. Returns the path of ``metadata.yaml``.
        """
        with self._lock:
            if self._closed:
                return self._dir / "metadata.yaml"
            self._closed = True
            self._finish_file()
            self._routes = {}
            return write_metadata_file(self._dir, self._metadata(self._done_files))

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"BagWriter({str(self._dir)!r}, {state}, topics={len(self._topics)})"
