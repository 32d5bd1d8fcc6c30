"""rosbag2 ``metadata.yaml`` (version 9): building, emitting yaml-cpp style, atomic writing.

The key structure mirrors ``convert<rosbag2_storage::BagMetadata>::encode`` (rosbag2_storage
``yaml.hpp``, Jazzy)::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: N}
      starting_time: {nanoseconds_since_epoch: N}
      message_count: N
      topics_with_message_count:
        - topic_metadata: {name, type, serialization_format, offered_qos_profiles: [...],
                           type_description_hash}
          message_count: N
      compression_format: ""
      compression_mode: ""
      relative_file_paths: [...]
      files: [{path, starting_time: {nanoseconds_since_epoch}, duration: {nanoseconds},
               message_count}]
      custom_data: ~
      ros_distro: jazzy

The MCAP ``rosbag2`` Metadata record's ``serialized_metadata`` holds the inner mapping
(without the ``rosbag2_bagfile_information`` key), as ``MCAPStorage::update_metadata`` dumps it.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._yaml import dump_yaml
from .qos import QosProfile, qos_profiles_to_list

__all__ = [
    "METADATA_VERSION",
    "ROS_DISTRO",
    "METADATA_FILENAME",
    "TopicInfo",
    "FileInfo",
    "build_metadata",
    "metadata_yaml_text",
    "serialized_metadata_text",
    "write_metadata_file",
]

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
METADATA_FILENAME = "metadata.yaml"


@dataclass
class TopicInfo:
    """One topic of a bag: what ``topics_with_message_count`` lists for it."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag: its relative path, first log time, span and count."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


def _topic_entry(topic: TopicInfo) -> dict[str, Any]:
    return {
        "topic_metadata": {
            "name": topic.name,
            "type": topic.type,
            "serialization_format": topic.serialization_format,
            "offered_qos_profiles": qos_profiles_to_list(topic.offered_qos_profiles),
            "type_description_hash": topic.type_description_hash,
        },
        "message_count": topic.message_count,
    }


def _file_entry(info: FileInfo) -> dict[str, Any]:
    return {
        "path": info.path,
        "starting_time": {"nanoseconds_since_epoch": info.starting_time_ns},
        "duration": {"nanoseconds": info.duration_ns},
        "message_count": info.message_count,
    }


def build_metadata(topics: list[TopicInfo], files: list[FileInfo], *,
                   custom_data: dict[str, str] | None = None,
                   compression_format: str = "", compression_mode: str = "",
                   storage_identifier: str = "mcap", ros_distro: str = ROS_DISTRO) -> dict:
    """The inner ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order.

    Bag-level ``starting_time``/``duration``/``message_count`` are derived from ``files``
    (files without messages do not affect the time span).
    """
    if custom_data is not None:
        bad = {k: v for k, v in custom_data.items()
               if not isinstance(k, str) or not isinstance(v, str)}
        if bad:
            raise TypeError(f"custom_data keys and values must be str, got {bad!r}")
    with_msgs = [f for f in files if f.message_count > 0]
    start = min((f.starting_time_ns for f in with_msgs), default=0)
    end = max((f.starting_time_ns + f.duration_ns for f in with_msgs), default=0)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": storage_identifier,
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [_topic_entry(t) for t in topics],
        "compression_format": compression_format,
        "compression_mode": compression_mode,
        "relative_file_paths": [f.path for f in files],
        "files": [_file_entry(f) for f in files],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def metadata_yaml_text(metadata: dict) -> str:
    """The ``metadata.yaml`` file content for an inner metadata mapping."""
    return dump_yaml({"rosbag2_bagfile_information": metadata})


def serialized_metadata_text(metadata: dict) -> str:
    """The ``serialized_metadata`` value of the MCAP ``rosbag2`` Metadata record."""
    return dump_yaml(metadata)


#: mode of the files of a bag (before the umask), as rosbag2 writes them: rw-r--r--
FILE_MODE = 0o644


def current_umask() -> int:
    """The process umask (read from /proc where it can be, else set and restored)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """:data:`FILE_MODE` under the umask (0644 with the usual umask 022)."""
    return FILE_MODE & ~current_umask()


def write_metadata_file(bag_dir: str | os.PathLike, metadata: dict) -> Path:
    """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, fsync, rename) with the
    mode rosbag2 gives it (:func:`file_mode`, not mkstemp's 0600)."""
    bag_dir = Path(bag_dir)
    target = bag_dir / METADATA_FILENAME
    text = metadata_yaml_text(metadata)
    fd, tmp_name = tempfile.mkstemp(prefix=".metadata.", suffix=".yaml.tmp", dir=bag_dir)
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        raise
    return target
