"""rosbag2 bag metadata (version 9) as finger_tap writes it: QoS durations, counts, time span, what is missing."""

from __future__ import annotations

import yaml

from finger_tap.io.bag_metadata import (
    MISSING_KEY,
    STOPPED_KEY,
    BagSummary,
    QosOffer,
    TopicRecord,
    missing_of,
    qos_profiles_yaml,
    ros_distro,
)

RMW_DURATION_INFINITE = 2**63 - 1  # ns, rmw/time.h


def summary(**fields) -> BagSummary:
    values = dict(topics=[TopicRecord("/joint_states", "sensor_msgs/msg/JointState", count=7),
                          TopicRecord("/clock", "rosgraph_msgs/msg/Clock", count=5)],
                  start_ns=1_000_000_000, end_ns=3_500_000_000, files=["run.mcap"])
    values.update(fields)
    return BagSummary(**values)


def test_qos_durations_are_sec_and_nsec_and_infinite_by_default():
    node = QosOffer(deadline=1_500_000_007, reliability="best_effort", depth=3).as_yaml_node()
    assert node["deadline"] == {"sec": 1, "nsec": 500_000_007}
    assert node["lifespan"] == node["liveliness_lease_duration"] == {
        "sec": RMW_DURATION_INFINITE // 10**9, "nsec": RMW_DURATION_INFINITE % 10**9}
    assert (node["reliability"], node["depth"], node["history"], node["durability"]) == (
        "best_effort", 3, "keep_last", "volatile")
    assert qos_profiles_yaml([]) == ""
    assert yaml.safe_load(qos_profiles_yaml([QosOffer(), QosOffer(durability="transient_local")])) == [
        QosOffer().as_yaml_node(), QosOffer(durability="transient_local").as_yaml_node()]


def test_counts_and_time_span():
    meta = yaml.safe_load(summary().serialized())
    assert meta["version"] == 9 and meta["message_count"] == 12
    assert meta["duration"] == {"nanoseconds": 2_500_000_000}
    assert meta["starting_time"] == {"nanoseconds_since_epoch": 1_000_000_000}
    assert [(t["topic_metadata"]["name"], t["message_count"]) for t in meta["topics_with_message_count"]] == [
        ("/joint_states", 7), ("/clock", 5)]
    assert meta["files"] == [{"path": "run.mcap", "starting_time": {"nanoseconds_since_epoch": 1_000_000_000},
                              "duration": {"nanoseconds": 2_500_000_000}, "message_count": 12}]
    assert yaml.safe_load(summary(end_ns=0).metadata_yaml())["rosbag2_bagfile_information"]["duration"] == {
        "nanoseconds": 0}  # never negative


def test_what_a_recording_lacks_round_trips():
    missing = {"/joint_states": 3, "/clock": 1}
    meta = yaml.safe_load(summary(missing=missing).serialized())
    assert missing_of(meta) == missing and STOPPED_KEY not in meta["custom_data"]
    stopped = yaml.safe_load(summary(stopped_early="disk full").metadata_yaml())["rosbag2_bagfile_information"]
    assert stopped["custom_data"][STOPPED_KEY] == "disk full" and missing_of(stopped) == {}
    assert missing_of(None) is None and missing_of({}) is None and missing_of({"custom_data": {}}) is None
    assert missing_of({"custom_data": None}) is None
    assert missing_of({"custom_data": {MISSING_KEY: "{}"}}) == {}


def test_ros_distro_follows_the_environment(monkeypatch):
    monkeypatch.setenv("ROS_DISTRO", "rolling")
    assert ros_distro() == "rolling"
    monkeypatch.delenv("ROS_DISTRO")
    assert ros_distro() == "kilted"


def test_the_default_offer_is_rmws_default_profile():
    from rclpy.qos import QoSPresetProfiles

    # rmw's services default is its default profile: keep_last 10, reliable, volatile
    default, offer = QoSPresetProfiles.get_from_short_key("services_default"), QosOffer()
    assert (offer.history, offer.depth, offer.reliability, offer.durability, offer.avoid_ros_namespace_conventions
            ) == (default.history.name.lower(), default.depth, default.reliability.name.lower(),
                  default.durability.name.lower(), default.avoid_ros_namespace_conventions)


def test_the_text_is_laid_out_as_ros2_bag_record_writes_it():
    """Keys in rosbag2's order (version first), QoS profiles as a block list: what `ros2 bag record` writes."""
    assert qos_profiles_yaml([QosOffer()]).startswith("- history: keep_last\n  depth: 10\n  reliability: reliable\n")
    assert summary().serialized().startswith("version: 9\nstorage_identifier: mcap\nduration:\n")
    assert summary().metadata_yaml().startswith("rosbag2_bagfile_information:\n  version: 9\n")


def test_what_a_recording_lacks_is_one_line_of_custom_data():
    """A flow mapping, topics sorted: one line under custom_data, as `ros2 bag info` lists each entry."""
    node = summary(missing={"/joint_states": 3, "/clock": 1}).as_yaml_node()
    assert node["custom_data"][MISSING_KEY] == "{/clock: 1, /joint_states: 3}"


def test_a_publishers_profile_is_offered_in_rosbag2s_names():
    """An rclpy profile as the graph reports it, every policy away from its default: rosbag2's lower-case names
    ("keep_all", "best_effort", "transient_local", "manual_by_topic"), durations to the ns."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    profile = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=7, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL, deadline=Duration(seconds=1, nanoseconds=5),
                         lifespan=Duration(seconds=2), liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                         liveliness_lease_duration=Duration(nanoseconds=3_000_000_007),
                         avoid_ros_namespace_conventions=True)
    assert QosOffer.of(profile) == QosOffer("keep_all", 7, "best_effort", "transient_local", 1_000_000_005,
                                            2_000_000_000, "manual_by_topic", 3_000_000_007, True)
    assert QosOffer.of(QoSProfile(depth=10, liveliness=LivelinessPolicy.AUTOMATIC,
                                  deadline=Duration(nanoseconds=RMW_DURATION_INFINITE),
                                  lifespan=Duration(nanoseconds=RMW_DURATION_INFINITE),
                                  liveliness_lease_duration=Duration(nanoseconds=RMW_DURATION_INFINITE))) == QosOffer()
