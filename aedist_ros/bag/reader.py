"""Read rosbag2 MCAP bags without ROS, tolerating crashes and damage.

``open_bag(path)`` accepts a bag directory (with or without ``metadata.yaml``) or a bare
``.mcap`` file. Iterating gives ``(topic, type_name, log_time_ns, data)`` tuples of the raw
CDR bytes; :meth:`Bag.decoded_messages` decodes them with ``mcap_ros2`` (from the schemas
stored in the file, so the message packages need not be installed). A truncated or damaged
file yields what could be read; :attr:`Bag.report` (a :class:`ReadReport`) says what was
skipped. Nothing is raised for damage inside a file.

CLI: ``python -m aedist_ros.bag.reader info <path> [--json]`` (console script ``bag_info``).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple

import yaml

from ._mcap_io import McapScan, RawMessage, enable_mcap_zstd
from .errors import BagReadError
from .metadata import METADATA_FILENAME
from .qos import parse_qos_profiles

__all__ = ["BagMessage", "BagRecord", "DecodedBagMessage", "ReadReport", "Bag", "open_bag",
           "bag_info", "format_info", "find_bag_files", "main"]

_MAX_ERRORS = 100
_SPLIT_RE = re.compile(r"^(?P<base>.+)_(?P<index>[0-9]+)\.mcap$")


class BagMessage(NamedTuple):
    """One message as stored: topic, type, receive time (ns) and the CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


class DecodedBagMessage(NamedTuple):
    """One message decoded by ``mcap_ros2`` (attribute access like the ROS message)."""

    topic: str
    type_name: str
    log_time_ns: int
    message: Any


class BagRecord(NamedTuple):
    """Everything stored for a message, including publish time and sequence."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class ReadReport:
    """What a pass over a bag read and what it had to skip.

    Attributes:
        messages_read: messages yielded.
        messages_skipped: messages known to exist but unreadable (damaged chunks, decode
            failures). Messages in a cut-off final record are not countable and appear only
            as ``truncated``.
        truncated: some file ended inside a record (e.g. the process was killed mid-write).
        unfinished_files: files without summary/footer (never closed; see ``reindex_bag``).
        errors: human-readable descriptions (at most 100 kept; ``errors_dropped`` counts
            the rest).
    """

    messages_read: int = 0
    messages_skipped: int = 0
    truncated: bool = False
    unfinished_files: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    errors_dropped: int = 0

    def add_error(self, text: str) -> None:
        """Record an error, keeping at most 100."""
        if len(self.errors) < _MAX_ERRORS:
            self.errors.append(text)
        else:
            self.errors_dropped += 1

    @property
    def ok(self) -> bool:
        """Nothing was skipped, nothing truncated, no errors."""
        return not (self.messages_skipped or self.truncated or self.errors
                    or self.unfinished_files)


def find_bag_files(bag_dir: Path) -> list[Path]:
    """The ``.mcap`` files of a bag directory, in order.

    Files named ``<name>_<N>.mcap`` come first sorted by ``N`` (the names rosbag2 writes and
    ``ros2 bag reindex`` picks up), then any other ``.mcap`` in name order.
    """
    numbered: list[tuple[int, Path]] = []
    others: list[Path] = []
    for path in bag_dir.iterdir():
        if not path.is_file() or path.suffix != ".mcap":
            continue
        match = _SPLIT_RE.match(path.name)
        if match:
            numbered.append((int(match.group("index")), path))
        else:
            others.append(path)
    return [p for _, p in sorted(numbered)] + sorted(others)


def _read_metadata_yaml(bag_dir: Path, report: ReadReport) -> dict | None:
    path = bag_dir / METADATA_FILENAME
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        return data["rosbag2_bagfile_information"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
        report.add_error(f"{METADATA_FILENAME} unreadable ({exc}); using the .mcap files")
        return None


def _merge_scan(report: ReadReport, scan: McapScan) -> None:
    """Fold one file's scan results into a report."""
    report.messages_skipped += scan.messages_skipped
    report.truncated = report.truncated or scan.truncated
    if not scan.finished:
        report.unfinished_files.append(scan.path.name)
    for error in scan.errors:
        report.add_error(error)


class Bag:
    """A bag opened for reading (directory or bare ``.mcap``).

    Every iteration re-reads the files and replaces :attr:`report`.

    Raises (on construction):
        FileNotFoundError: the path does not exist.
        BagReadError: it is neither an ``.mcap`` file nor a directory holding one.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.report = ReadReport()
        self.metadata: dict | None = None
        if not self.path.exists():
            raise FileNotFoundError(f"no bag at {str(self.path)!r}: pass a bag directory or "
                                    "an .mcap file")
        self.files = self._resolve_files()
        enable_mcap_zstd()

    def _resolve_files(self) -> list[Path]:
        if self.path.is_file():
            if self.path.suffix != ".mcap":
                raise BagReadError(f"{str(self.path)!r} is not an .mcap file; pass a bag "
                                   "directory or an .mcap file")
            return [self.path]
        self.metadata = _read_metadata_yaml(self.path, self.report)
        files = find_bag_files(self.path)
        if self.metadata:
            listed = [self.path / Path(p).name
                      for p in self.metadata.get("relative_file_paths", [])]
            if listed and all(p.is_file() for p in listed):
                files = listed + [f for f in files if f not in listed]
        if not files:
            raise BagReadError(f"bag directory {str(self.path)!r} holds no .mcap file "
                               "(this reader handles the MCAP storage only)")
        return files

    # ------------------------------------------------------------------ iteration
    def records(self, topics: Iterable[str] | None = None) -> Iterator[BagRecord]:
        """Yield every readable message with all stored fields, file by file."""
        wanted = None if topics is None else set(topics)
        self.report = ReadReport()
        for path in self.files:
            yield from self._file_records(path, wanted)

    def _file_records(self, path: Path, wanted: set[str] | None) -> Iterator[BagRecord]:
        scan = McapScan(path)
        try:
            for raw in scan.messages():
                record = self._to_record(scan, raw)
                if record is None:
                    self.report.messages_skipped += 1
                    continue
                if wanted is not None and record.topic not in wanted:
                    continue
                self.report.messages_read += 1
                yield record
        except OSError as exc:
            self.report.add_error(f"{path.name}: read failed: {exc}")
        _merge_scan(self.report, scan)

    def _to_record(self, scan: McapScan, raw: RawMessage) -> BagRecord | None:
        channel = scan.channels.get(raw.channel_id)
        if channel is None:
            self.report.add_error(f"{scan.path.name}: message on unknown channel "
                                  f"{raw.channel_id} skipped")
            return None
        schema = scan.schemas.get(channel.schema_id)
        type_name = schema.name if schema is not None else ""
        return BagRecord(channel.topic, type_name, raw.log_time, raw.publish_time,
                         raw.sequence, raw.data)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Yield ``(topic, type_name, log_time_ns, data)`` for every readable message."""
        for rec in self.records(topics):
            yield BagMessage(rec.topic, rec.type_name, rec.log_time_ns, rec.data)

    __iter__ = messages

    def decoded_messages(self, topics: Iterable[str] | None = None
                         ) -> Iterator[DecodedBagMessage]:
        """Yield messages decoded with ``mcap_ros2`` from the stored ``ros2msg`` schemas.

        A message whose schema cannot be parsed or whose bytes do not decode is skipped and
        counted in ``report.messages_skipped`` (with an error line).
        """
        decoders = _Decoders()
        wanted = None if topics is None else set(topics)
        self.report = ReadReport()
        for path in self.files:
            scan = McapScan(path)
            for raw in scan.messages():
                decoded = self._decode(scan, raw, decoders, wanted)
                if decoded is not None:
                    yield decoded
            _merge_scan(self.report, scan)

    def _decode(self, scan: McapScan, raw: RawMessage, decoders: "_Decoders",
                wanted: set[str] | None) -> DecodedBagMessage | None:
        record = self._to_record(scan, raw)
        if record is None:
            self.report.messages_skipped += 1
            return None
        if wanted is not None and record.topic not in wanted:
            return None
        channel = scan.channels[raw.channel_id]
        try:
            decoder = decoders.get(scan, channel)
            message = decoder(raw.data)
        except Exception as exc:  # noqa: BLE001 - reported, never raised
            self.report.messages_skipped += 1
            self.report.add_error(f"{scan.path.name}: {record.topic} message at "
                                  f"{record.log_time_ns} ns not decoded: {exc}")
            return None
        self.report.messages_read += 1
        return DecodedBagMessage(record.topic, record.type_name, record.log_time_ns, message)

    def info(self) -> dict[str, Any]:
        """Same as :func:`bag_info` for this bag."""
        return _info(self)

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc_info: object) -> None:
        return None

    def __repr__(self) -> str:
        return f"Bag({str(self.path)!r}, files={[f.name for f in self.files]})"


class _Decoders:
    """mcap_ros2 decoders, one per (file, schema)."""

    def __init__(self) -> None:
        from mcap_ros2.decoder import DecoderFactory

        self._factory_cls = DecoderFactory
        self._cache: dict[tuple[Path, int], Any] = {}

    def get(self, scan: McapScan, channel: Any) -> Any:
        """The decoding function for a channel (raises if there is none)."""
        key = (scan.path, channel.schema_id)
        if key not in self._cache:
            schema = scan.schemas.get(channel.schema_id)
            decoder = self._factory_cls().decoder_for(channel.message_encoding, schema)
            if decoder is None:
                encoding = schema.encoding if schema is not None else "none"
                raise ValueError(f"no decoder for message encoding "
                                 f"{channel.message_encoding!r} with schema encoding "
                                 f"{encoding!r} (needs 'cdr' + 'ros2msg')")
            self._cache[key] = decoder
        return self._cache[key]


def open_bag(path: str | Path) -> Bag:
    """Open a bag directory or a bare ``.mcap`` for reading (see :class:`Bag`)."""
    return Bag(path)


# ---------------------------------------------------------------------- info
def _file_summary(path: Path) -> tuple[dict[str, Any], McapScan | None, Any]:
    """Per-file info from the MCAP summary when present, else from a scan."""
    from mcap.reader import make_reader

    size = path.stat().st_size
    try:
        with open(path, "rb") as handle:
            summary = make_reader(handle).get_summary()
        if summary is not None and summary.statistics is not None:
            stats = summary.statistics
            return ({"path": path.name, "size_bytes": size, "finished": True,
                     "readable": True, "message_count": stats.message_count,
                     "start_ns": stats.message_start_time,
                     "end_ns": stats.message_end_time}, None, summary)
    except Exception:  # noqa: BLE001 - fall back to a scan below
        pass
    scan = McapScan(path).run()
    return ({"path": path.name, "size_bytes": size, "finished": scan.finished,
             "readable": scan_usable(scan), "message_count": scan.message_count,
             "start_ns": scan.message_start_time, "end_ns": scan.message_end_time}, scan, None)


def scan_usable(scan: McapScan) -> bool:
    """A scanned file holds something (an MCAP file with at least one channel or message)."""
    return bool(scan.valid_magic and (scan.channels or scan.message_count))


def _topics_from(channels: dict, schemas: dict, counts: dict,
                 topics: dict[str, dict[str, Any]]) -> None:
    for cid, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        entry = topics.setdefault(channel.topic, {
            "name": channel.topic,
            "type": schema.name if schema is not None else "",
            "serialization_format": channel.message_encoding,
            "type_hash": channel.metadata.get("topic_type_hash", ""),
            "offered_qos_profiles": _qos_list(channel.metadata.get("offered_qos_profiles")),
            "message_count": 0,
        })
        entry["message_count"] += counts.get(cid, 0)


def _qos_list(text: str | None) -> list[dict[str, Any]]:
    try:
        return [p.to_dict() for p in parse_qos_profiles(text)]
    except (ValueError, TypeError, yaml.YAMLError):
        return []


def _info(bag: Bag) -> dict[str, Any]:
    files, topics, report = [], {}, ReadReport()
    for error in bag.report.errors:   # e.g. an unreadable metadata.yaml
        report.add_error(error)
    for path in bag.files:
        entry, scan, summary = _file_summary(path)
        files.append(entry)
        if summary is not None:
            _topics_from(summary.channels, summary.schemas,
                         summary.statistics.channel_message_counts, topics)
        else:
            _topics_from(scan.channels, scan.schemas, scan.channel_counts, topics)
            _merge_scan(report, scan)
    with_msgs = [f for f in files if f["message_count"]]
    start = min((f["start_ns"] for f in with_msgs), default=0)
    end = max((f["end_ns"] for f in with_msgs), default=0)
    return {
        "path": str(bag.path),
        "storage_identifier": "mcap",
        "has_metadata_yaml": bag.metadata is not None,
        "ros_distro": (bag.metadata or {}).get("ros_distro", ""),
        "files": files,
        "bag_size_bytes": sum(f["size_bytes"] for f in files),
        "message_count": sum(f["message_count"] for f in files),
        "start_ns": start,
        "end_ns": end,
        "duration_ns": end - start,
        "topics": sorted(topics.values(), key=lambda t: t["name"]),
        "report": asdict(report),
    }


def bag_info(path: str | Path) -> dict[str, Any]:
    """What ``ros2 bag info`` shows, as a dict.

    Keys: ``path``, ``storage_identifier``, ``has_metadata_yaml``, ``ros_distro``,
    ``files`` (per file: path, size_bytes, finished, message_count, start_ns, end_ns),
    ``bag_size_bytes``, ``message_count``, ``start_ns``, ``end_ns``, ``duration_ns``,
    ``topics`` (name, type, serialization_format, type_hash, offered_qos_profiles,
    message_count) and ``report`` (the :class:`ReadReport` of any file that had to be
    scanned because it has no summary).
    """
    return _info(open_bag(path))


def _human_size(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.1f} {unit}" if unit != "B" else f"{size} B"
        value /= 1024
    return f"{size} B"


def format_info(info: dict[str, Any]) -> str:
    """Render :func:`bag_info`'s dict like ``ros2 bag info`` prints it."""
    lines = [
        f"Files:             {', '.join(f['path'] for f in info['files'])}",
        f"Bag size:          {_human_size(info['bag_size_bytes'])}",
        f"Storage id:        {info['storage_identifier']}",
        f"ROS Distro:        {info['ros_distro'] or 'unknown'}",
        f"Duration:          {info['duration_ns'] / 1e9:.9f}s",
        f"Start:             {info['start_ns']} ns",
        f"End:               {info['end_ns']} ns",
        f"Messages:          {info['message_count']}",
        "Topic information:" + ("" if info["topics"] else " (none)"),
    ]
    for topic in info["topics"]:
        lines.append(f"    Topic: {topic['name']} | Type: {topic['type']} | "
                     f"Count: {topic['message_count']} | "
                     f"Serialization Format: {topic['serialization_format']}")
    unfinished = [f["path"] for f in info["files"] if not f["finished"]]
    if unfinished:
        lines.append(f"Unfinished files (no summary; run reindex_bag): {', '.join(unfinished)}")
    report = info["report"]
    if report["truncated"]:
        lines.append("Warning: a file ends in a cut-off record (crash); the tail is lost")
    for error in report["errors"]:
        lines.append(f"Warning: {error}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI: ``info <path> [--json]`` (``info`` may be omitted). Returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "info":
        args = args[1:]
    parser = argparse.ArgumentParser(
        prog="bag_info", description="Show what a rosbag2 MCAP bag holds (ROS-free).")
    parser.add_argument("path", help="bag directory or .mcap file")
    parser.add_argument("--json", action="store_true", help="print the info as JSON")
    ns = parser.parse_args(args)
    try:
        info = bag_info(ns.path)
    except (FileNotFoundError, BagReadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not any(f["readable"] for f in info["files"]):
        why = "; ".join(info["report"]["errors"][:2]) or "no channel and no message"
        print(f"error: {ns.path!r} holds no readable MCAP data ({why})", file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2) if ns.json else format_info(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
