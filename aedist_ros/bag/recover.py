"""Rebuild a bag's ``metadata.yaml`` from its ``.mcap`` files (after a crash or SIGKILL).

A recording that was killed leaves ``<bag_dir>/<name>_N.mcap`` without summary or footer,
and no ``metadata.yaml``. :func:`reindex` scans every ``.mcap`` record by record (a cut-off
final record is tolerated), then

* with ``repair=True`` (default) finishes each unfinished file in place: it cuts the
  unreadable tail (an incomplete record), restores the message indexes of a final chunk
  that lost them, and appends a ``rosbag2`` Metadata record, the data end record, a summary
  and the footer, so every MCAP reader (rosbags, mcap, rosbag2) opens it normally;
* writes ``metadata.yaml`` (version 9) atomically.

Messages of a chunk that never reached the disk are lost; everything in completed chunks is
kept. CLI: ``python -m aedist_ros.bag.recover <bag_dir> [--no-repair]`` (console script
``reindex_bag``); this is what to run after a recorder was killed.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ._mcap_io import McapScan, write_summary_tail
from .errors import BagReadError
from .metadata import (
    FileInfo, TopicInfo, build_metadata, serialized_metadata_text, write_metadata_file,
)
from .qos import parse_qos_profiles
from .reader import find_bag_files, scan_usable

__all__ = ["FileRecovery", "ReindexReport", "reindex", "main"]


@dataclass
class FileRecovery:
    """What reindexing found (and did) for one ``.mcap`` file."""

    path: str
    message_count: int = 0
    was_finished: bool = False
    truncated: bool = False
    repaired: bool = False
    bytes_dropped: int = 0
    messages_skipped: int = 0
    errors: list[str] = field(default_factory=list)


@dataclass
class ReindexReport:
    """Result of :func:`reindex`.

    Attributes:
        bag_dir: the bag directory.
        metadata_path: the ``metadata.yaml`` written.
        messages_recovered: messages listed in the new metadata (all files).
        truncated: some file ended inside a record (its tail was dropped).
        files: per-file details.
    """

    bag_dir: str
    metadata_path: str
    messages_recovered: int
    truncated: bool
    files: list[FileRecovery]

    @property
    def repaired_files(self) -> list[str]:
        """Files that were finished in place."""
        return [f.path for f in self.files if f.repaired]


def _check_dir(bag_dir: Path) -> list[Path]:
    if not bag_dir.exists():
        raise FileNotFoundError(f"no bag directory at {str(bag_dir)!r}")
    if not bag_dir.is_dir():
        raise BagReadError(f"{str(bag_dir)!r} is not a directory; pass the bag directory "
                           "(the one holding <name>_0.mcap)")
    files = find_bag_files(bag_dir)
    if not files:
        raise BagReadError(f"bag directory {str(bag_dir)!r} holds no .mcap file to reindex")
    return files


def _file_info(scan: McapScan) -> FileInfo:
    if scan.message_count == 0:
        return FileInfo(scan.path.name)
    return FileInfo(scan.path.name, scan.message_start_time,
                    scan.message_end_time - scan.message_start_time, scan.message_count)


def _topics(scans: list[McapScan]) -> list[TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for scan in scans:
        for cid, channel in scan.channels.items():
            info = topics.get(channel.topic)
            if info is None:
                schema = scan.schemas.get(channel.schema_id)
                try:
                    qos = parse_qos_profiles(channel.metadata.get("offered_qos_profiles"))
                except (ValueError, TypeError) as exc:
                    scan.errors.append(f"{channel.topic}: offered_qos_profiles unreadable "
                                       f"({exc}); recorded as []")
                    qos = []
                info = TopicInfo(channel.topic, schema.name if schema else "",
                                 channel.message_encoding, qos,
                                 channel.metadata.get("topic_type_hash", ""))
                topics[channel.topic] = info
            info.message_count += scan.channel_counts.get(cid, 0)
    return list(topics.values())


def _recovery(scan: McapScan) -> FileRecovery:
    return FileRecovery(path=scan.path.name, message_count=scan.message_count,
                        was_finished=scan.finished, truncated=scan.truncated,
                        messages_skipped=scan.messages_skipped, errors=list(scan.errors))


def reindex(bag_dir: str | Path, *, repair: bool = True) -> ReindexReport:
    """Rebuild ``<bag_dir>/metadata.yaml`` from the ``.mcap`` files alone.

    Args:
        bag_dir: the bag directory (files ``<name>_<N>.mcap``; other ``.mcap`` names are
            taken after them, in name order).
        repair: finish unfinished files in place (see the module docstring). With
            ``False`` the files are left untouched; rosbag2 and ``mcap`` still read them
            by scanning, but ``rosbags`` needs a finished file.

    Returns:
        A :class:`ReindexReport` (messages recovered, whether a tail was cut, per file).

    Raises:
        FileNotFoundError: ``bag_dir`` does not exist.
        BagReadError: it is not a directory, holds no ``.mcap``, or no ``.mcap`` holds a
            channel or a message (then nothing is written and no file is touched).
    """
    bag_dir = Path(bag_dir)
    paths = _check_dir(bag_dir)
    scans = [McapScan(path, collect_index=repair).run() for path in paths]
    if not any(scan_usable(scan) for scan in scans):
        errors = "; ".join(e for scan in scans for e in scan.errors[:1]) or \
            "no channel and no message"
        raise BagReadError(f"bag directory {str(bag_dir)!r} holds nothing to recover "
                           f"({errors}); nothing was written")
    files = [_file_info(scan) for scan in scans]
    metadata = build_metadata(_topics(scans), files)
    recoveries = [_recovery(scan) for scan in scans]
    if repair:
        text = serialized_metadata_text(metadata)
        for scan, rec in zip(scans, recoveries):
            if not scan.finished and scan_usable(scan):
                rec.bytes_dropped = write_summary_tail(scan, {"serialized_metadata": text})
                rec.repaired = True
    target = write_metadata_file(bag_dir, metadata)
    return ReindexReport(bag_dir=str(bag_dir), metadata_path=str(target),
                         messages_recovered=metadata["message_count"],
                         truncated=any(s.truncated for s in scans), files=recoveries)


def _print_report(report: ReindexReport) -> None:
    print(f"reindexed {report.bag_dir}: {report.messages_recovered} messages recovered")
    for rec in report.files:
        state = "finished" if rec.was_finished else ("repaired" if rec.repaired
                                                     else "unfinished")
        tail = f", dropped {rec.bytes_dropped} trailing bytes" if rec.bytes_dropped else ""
        print(f"  {rec.path}: {rec.message_count} messages, {state}{tail}")
        for error in rec.errors:
            print(f"    warning: {error}")
    if report.truncated:
        print("  the tail was truncated (the last, partly written record is lost)")
    print(f"wrote {report.metadata_path}")


def main(argv: list[str] | None = None) -> int:
    """CLI entry point (``reindex_bag``). Returns the process exit code."""
    parser = argparse.ArgumentParser(
        prog="reindex_bag",
        description="Rebuild metadata.yaml of a rosbag2 MCAP bag from its .mcap files "
                    "(run this after a recorder was killed).")
    parser.add_argument("bag_dir", help="the bag directory")
    parser.add_argument("--no-repair", action="store_true",
                        help="do not finish unfinished .mcap files in place")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    ns = parser.parse_args(argv)
    try:
        report = reindex(ns.bag_dir, repair=not ns.no_repair)
    except (FileNotFoundError, BagReadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if ns.json:
        print(json.dumps({**asdict(report), "repaired_files": report.repaired_files}))
    else:
        _print_report(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
