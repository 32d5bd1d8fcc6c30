"""QoS profiles as rosbag2 (Jazzy, metadata version 9) records them, without rclpy.

rosbag2 stores the QoS profiles offered by a topic's publishers twice:

* in ``metadata.yaml`` (version 9) as a YAML *list of mappings* under
  ``topic_metadata.offered_qos_profiles``;
* in the MCAP channel metadata key ``offered_qos_profiles`` as a *string*: that same list
  dumped by yaml-cpp (``rosbag2_storage::serialize_rclcpp_qos_vector``, version 9).

Each profile has these keys, in this order (``convert<rclcpp::QoS>::encode`` in
``rosbag2_storage/qos.cpp``)::

    - history: keep_last
      depth: 10
      reliability: reliable
      durability: volatile
      deadline:
        sec: 0
        nsec: 0
      lifespan:
        sec: 0
        nsec: 0
      liveliness: automatic
      liveliness_lease_duration:
        sec: 0
        nsec: 0
      avoid_ros_namespace_conventions: false

Policies are the strings of ``rmw_qos_*_policy_to_str`` (plus ``unknown``). Durations are
``rmw_time_t`` ``{sec, nsec}``: ``{0, 0}`` means "default / unspecified" and
``{9223372036, 854775807}`` (``RMW_DURATION_INFINITE``) means infinite.

The ROS node layer converts an ``rclpy.qos.QoSProfile`` into :class:`QosProfile` (every
rclpy policy enum's ``value`` is accepted as is, and so is its lower-cased ``name``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import yaml

from ._yaml import dump_yaml

__all__ = [
    "HISTORY_POLICIES",
    "RELIABILITY_POLICIES",
    "DURABILITY_POLICIES",
    "LIVELINESS_POLICIES",
    "QosTime",
    "QosProfile",
    "DURATION_DEFAULT",
    "DURATION_INFINITE",
    "qos_profiles_to_list",
    "dump_qos_profiles",
    "parse_qos_profiles",
]

# rmw enum value -> rosbag2 v9 string (rmw/types.h, rmw/qos_string_conversions.c).
HISTORY_POLICIES = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY_POLICIES = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                        4: "best_available"}
DURABILITY_POLICIES = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
                       4: "best_available"}
# 2 is the deprecated MANUAL_BY_NODE, which rmw cannot stringify: recorded as "unknown".
LIVELINESS_POLICIES = {0: "system_default", 1: "automatic", 2: "unknown",
                       3: "manual_by_topic", 4: "unknown", 5: "best_available"}

_UINT64_MAX = 2**64 - 1


@dataclass(frozen=True)
class QosTime:
    """An ``rmw_time_t``: whole seconds plus nanoseconds (both non-negative)."""

    sec: int = 0
    nsec: int = 0

    def __post_init__(self) -> None:
        for name in ("sec", "nsec"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"QosTime.{name} must be an int, got {type(value).__name__}")
            if not 0 <= value <= _UINT64_MAX:
                raise ValueError(f"QosTime.{name} must be in [0, 2**64-1], got {value}")

    @classmethod
    def from_ns(cls, nanoseconds: int) -> "QosTime":
        """Build from a total number of nanoseconds (as ``rmw_time_from_nsec``)."""
        if isinstance(nanoseconds, bool) or not isinstance(nanoseconds, int):
            raise TypeError(f"nanoseconds must be an int, got {type(nanoseconds).__name__}")
        if nanoseconds < 0:
            raise ValueError(f"nanoseconds must be >= 0, got {nanoseconds}")
        return cls(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)

    def to_dict(self) -> dict[str, int]:
        """``{'sec': ..., 'nsec': ...}``."""
        return {"sec": self.sec, "nsec": self.nsec}


#: ``{0, 0}``: rmw's "use the default" (what ``rclpy`` gives for an unset ``Duration``).
DURATION_DEFAULT = QosTime(0, 0)
#: ``RMW_DURATION_INFINITE``.
DURATION_INFINITE = QosTime(9223372036, 854775807)


def _policy(value: Any, table: dict[int, str], what: str) -> str:
    allowed = sorted(set(table.values()))
    if isinstance(value, bool):
        raise TypeError(f"{what} must be a string or an rmw enum int, got bool")
    if isinstance(value, int):
        if value not in table:
            raise ValueError(f"{what} int {value} is not an rmw {what} value; allowed: "
                             f"{sorted(table)} or names {allowed}")
        return table[value]
    if isinstance(value, str):
        name = value.lower()
        if name not in allowed:
            raise ValueError(f"{what} {value!r} is not allowed; allowed: {allowed}")
        return name
    raise TypeError(f"{what} must be a string such as {allowed[0]!r} or an rmw enum int, "
                    f"got {type(value).__name__}")


def _qos_time(value: Any, what: str) -> QosTime:
    if isinstance(value, QosTime):
        return value
    if isinstance(value, Mapping):
        try:
            return QosTime(value["sec"], value["nsec"])
        except KeyError as exc:
            raise ValueError(f"{what} mapping needs keys 'sec' and 'nsec', missing {exc}") \
                from None
    if isinstance(value, tuple) and len(value) == 2:
        return QosTime(*value)
    if isinstance(value, int) and not isinstance(value, bool):
        return QosTime.from_ns(value)
    raise TypeError(f"{what} must be a QosTime, a (sec, nsec) tuple, a {{'sec', 'nsec'}} "
                    f"mapping or an int number of nanoseconds, got {type(value).__name__}")


@dataclass(frozen=True)
class QosProfile:
    """A publisher's QoS, in the terms rosbag2 records.

    Every policy accepts the rosbag2 string (case-insensitive) or the rmw/rclpy enum int;
    every duration accepts a :class:`QosTime`, ``(sec, nsec)``, ``{'sec', 'nsec'}`` or an
    int of nanoseconds. Values are normalised on construction.

    Attributes:
        history: ``keep_last`` | ``keep_all`` | ``system_default`` | ``unknown``.
        depth: history depth (only meaningful with ``keep_last``), >= 0.
        reliability: ``reliable`` | ``best_effort`` | ``system_default`` |
            ``best_available`` | ``unknown``.
        durability: ``volatile`` | ``transient_local`` | ``system_default`` |
            ``best_available`` | ``unknown``.
        deadline: max expected period between messages (``{0,0}`` = default).
        lifespan: age after which a message is dropped (``{0,0}`` = default).
        liveliness: ``automatic`` | ``manual_by_topic`` | ``system_default`` |
            ``best_available`` | ``unknown``.
        liveliness_lease_duration: liveliness lease (``{0,0}`` = default).
        avoid_ros_namespace_conventions: rmw flag, normally ``False``.
    """

    history: Any = "keep_last"
    depth: int = 10
    reliability: Any = "reliable"
    durability: Any = "volatile"
    deadline: Any = field(default=DURATION_DEFAULT)
    lifespan: Any = field(default=DURATION_DEFAULT)
    liveliness: Any = "automatic"
    liveliness_lease_duration: Any = field(default=DURATION_DEFAULT)
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        norm = object.__setattr__
        norm(self, "history", _policy(self.history, HISTORY_POLICIES, "history"))
        norm(self, "reliability",
             _policy(self.reliability, RELIABILITY_POLICIES, "reliability"))
        norm(self, "durability", _policy(self.durability, DURABILITY_POLICIES, "durability"))
        norm(self, "liveliness", _policy(self.liveliness, LIVELINESS_POLICIES, "liveliness"))
        for name in ("deadline", "lifespan", "liveliness_lease_duration"):
            norm(self, name, _qos_time(getattr(self, name), name))
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise ValueError(f"depth must be an int >= 0, got {self.depth!r}")
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise TypeError("avoid_ros_namespace_conventions must be a bool, got "
                            f"{type(self.avoid_ros_namespace_conventions).__name__}")

    def to_dict(self) -> dict[str, Any]:
        """The rosbag2 v9 mapping, keys in rosbag2's order."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": self.deadline.to_dict(),
            "lifespan": self.lifespan.to_dict(),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": self.liveliness_lease_duration.to_dict(),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "QosProfile":
        """Build from a rosbag2 mapping (v9 strings or v8 ints); missing keys use defaults."""
        if not isinstance(data, Mapping):
            raise TypeError(f"a QoS profile must be a mapping, got {type(data).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown QoS keys {sorted(unknown)}; allowed: {sorted(known)}")
        return cls(**dict(data))


def qos_profiles_to_list(profiles: Iterable[QosProfile]) -> list[dict[str, Any]]:
    """The list of mappings written under ``offered_qos_profiles`` in ``metadata.yaml``."""
    out = []
    for profile in profiles:
        if not isinstance(profile, QosProfile):
            raise TypeError("offered QoS profiles must be QosProfile instances, got "
                            f"{type(profile).__name__}")
        out.append(profile.to_dict())
    return out


def dump_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """The channel-metadata string: the profile list as yaml-cpp's ``YAML::Dump`` writes it.

    An empty list dumps as ``[]`` (yaml-cpp's output for an empty sequence).
    """
    items = qos_profiles_to_list(profiles)
    if not items:
        return "[]"
    return dump_yaml(items).rstrip("\n")


def parse_qos_profiles(text_or_list: str | list | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` (channel string or metadata list) into profiles.

    Accepts v9 string enums and v8 integer enums; ``''``/``None`` give ``[]``.
    """
    if text_or_list in (None, ""):
        return []
    items = yaml.safe_load(text_or_list) if isinstance(text_or_list, str) else text_or_list
    if items is None:
        return []
    if not isinstance(items, list):
        raise ValueError("offered_qos_profiles must be a YAML list of mappings, got "
                         f"{type(items).__name__}")
    return [QosProfile.from_dict(item) for item in items]
