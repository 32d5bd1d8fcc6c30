"""Tests for aedist_ros.bag.qos: rosbag2 v9 offered_qos_profiles."""

import pytest
import yaml

from aedist_ros.bag.qos import (
    DURATION_DEFAULT, DURATION_INFINITE, QosProfile, QosTime, dump_qos_profiles,
    parse_qos_profiles, qos_profiles_to_list,
)

# What rosbag2 (yaml-cpp YAML::Dump of convert<rclcpp::QoS>::encode, version 9) writes for
# a reliable keep_last(10) publisher whose durations the rmw reports as infinite.
EXPECTED_DUMP = """\
- history: keep_last
  depth: 10
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def infinite_profile(**kw):
    return QosProfile(deadline=DURATION_INFINITE, lifespan=DURATION_INFINITE,
                      liveliness_lease_duration=DURATION_INFINITE, **kw)


def test_dump_matches_rosbag2_format_exactly():
    assert dump_qos_profiles([infinite_profile()]) == EXPECTED_DUMP


def test_dump_two_profiles_and_empty():
    text = dump_qos_profiles([QosProfile(), QosProfile(history="keep_all", depth=0,
                                                       durability="transient_local")])
    items = yaml.safe_load(text)
    assert [i["history"] for i in items] == ["keep_last", "keep_all"]
    assert items[1]["durability"] == "transient_local"
    assert list(items[0]) == ["history", "depth", "reliability", "durability", "deadline",
                              "lifespan", "liveliness", "liveliness_lease_duration",
                              "avoid_ros_namespace_conventions"]
    assert dump_qos_profiles([]) == "[]"


def test_rosbags_parses_dump():
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2.metadata import parse_qos

    parsed = parse_qos(dump_qos_profiles([infinite_profile(reliability="best_effort")]))
    assert parsed[0].history == QosHistory.KEEP_LAST
    assert parsed[0].reliability == QosReliability.BEST_EFFORT
    assert parsed[0].durability == QosDurability.VOLATILE
    assert (parsed[0].deadline.sec, parsed[0].deadline.nsec) == (9223372036, 854775807)
    assert parsed[0].depth == 10


def test_roundtrip_through_text_and_list():
    profiles = [QosProfile(depth=3, reliability="best_available", liveliness="manual_by_topic",
                           deadline=QosTime.from_ns(1_500_000_000), lifespan=(2, 5))]
    assert parse_qos_profiles(dump_qos_profiles(profiles)) == profiles
    assert parse_qos_profiles(qos_profiles_to_list(profiles)) == profiles
    assert profiles[0].deadline == QosTime(1, 500_000_000)
    assert parse_qos_profiles("") == [] and parse_qos_profiles(None) == []


def test_v8_integer_enums_are_read():
    v8 = ("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n"
          "  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n"
          "  liveliness_lease_duration: {sec: 0, nsec: 0}\n"
          "  avoid_ros_namespace_conventions: false\n")
    (profile,) = parse_qos_profiles(v8)
    assert (profile.history, profile.reliability, profile.durability) == \
        ("keep_last", "best_effort", "transient_local")


def test_rclpy_enum_values_map_to_rosbag2_strings():
    from rclpy.qos import (
        DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy,
    )

    for enum, key in ((HistoryPolicy, "history"), (ReliabilityPolicy, "reliability"),
                      (DurabilityPolicy, "durability"), (LivelinessPolicy, "liveliness")):
        for member in enum:
            assert getattr(QosProfile(**{key: member}), key) == member.name.lower()
            assert getattr(QosProfile(**{key: member.value}), key) == member.name.lower()
    rclpy_profile = QoSProfile(depth=7)
    converted = QosProfile(history=rclpy_profile.history, depth=rclpy_profile.depth,
                           reliability=rclpy_profile.reliability,
                           durability=rclpy_profile.durability,
                           deadline=rclpy_profile.deadline.nanoseconds,
                           lifespan=rclpy_profile.lifespan.nanoseconds,
                           liveliness=rclpy_profile.liveliness,
                           liveliness_lease_duration=(
                               rclpy_profile.liveliness_lease_duration.nanoseconds))
    assert converted == QosProfile(depth=7, liveliness="system_default")
    assert converted.deadline == DURATION_DEFAULT


@pytest.mark.parametrize("kwargs, exc, text", [
    ({"history": "keep_some"}, ValueError, "allowed"),
    ({"reliability": 9}, ValueError, "rmw"),
    ({"durability": 1.5}, TypeError, "string"),
    ({"liveliness": True}, TypeError, "bool"),
    ({"depth": -1}, ValueError, "depth"),
    ({"depth": 2.0}, ValueError, "depth"),
    ({"deadline": "1s"}, TypeError, "QosTime"),
    ({"lifespan": -5}, ValueError, ">= 0"),
    ({"lifespan": {"sec": 1}}, ValueError, "nsec"),
    ({"avoid_ros_namespace_conventions": 1}, TypeError, "bool"),
])
def test_bad_profiles(kwargs, exc, text):
    with pytest.raises(exc, match=text):
        QosProfile(**kwargs)


def test_bad_profile_lists():
    with pytest.raises(TypeError, match="QosProfile"):
        dump_qos_profiles([{"history": "keep_last"}])
    with pytest.raises(ValueError, match="list"):
        parse_qos_profiles("history: keep_last")
    with pytest.raises(ValueError, match="unknown QoS keys"):
        parse_qos_profiles([{"histroy": "keep_last"}])
    with pytest.raises(ValueError, match=r"\[0, 2\*\*64-1\]"):
        QosTime(2**64, 0)
