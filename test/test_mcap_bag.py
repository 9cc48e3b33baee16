"""rosbag2-compatible MCAP writing and tolerant reading (finger_tap.io.mcap_bag), no middleware."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from fixtures.synthetic import Samples, trajectory, write_bag
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from finger_tap.errors import InputError
from finger_tap.io.mcap_bag import BagWriter, QosOffer, TopicMessages, field_value, message_definition, read_bag

DELIMITER = "=" * 80


@pytest.fixture(scope="module")
def samples() -> Samples:
    traj, task = trajectory(rate=1000.0, duration=0.5)
    return Samples(traj, task)


@pytest.fixture(scope="module")
def recording(tmp_path_factory, samples) -> tuple:
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    return path, write_bag(path, samples, chunk_size=16 * 1024)


def test_joint_state_definition_is_rosbag2_concatenation():
    text = message_definition("sensor_msgs/msg/JointState")
    assert text.splitlines()[0].startswith("# This is a message that holds data")
    assert text.count("MSG: std_msgs/Header") == 1 and text.count("MSG: builtin_interfaces/Time") == 1
    assert f"\n{DELIMITER}\nMSG: std_msgs/Header\n" in text
    assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")


def test_float64_multi_array_definition_lists_each_dependency_once():
    text = message_definition("std_msgs/msg/Float64MultiArray")
    assert [line for line in text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: std_msgs/MultiArrayLayout", "MSG: std_msgs/MultiArrayDimension"]


def test_unknown_type_is_an_input_error():
    with pytest.raises(InputError, match="no_such_msgs/msg/Nope"):
        message_definition("no_such_msgs/msg/Nope")


def test_file_is_rosbag2_shaped(recording):
    path, counts = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        rosbag2 = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {s.name for s in summary.schemas.values()} >= {"sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert len(summary.chunk_indexes) > 1 and all(ci.message_index_offsets for ci in summary.chunk_indexes)
    by_topic = {c.topic: c for c in summary.channels.values()}
    qos = yaml.safe_load(by_topic["/excitation_coefficients"].metadata["offered_qos_profiles"])
    assert qos[0]["durability"] == "transient_local" and qos[0]["reliability"] == "reliable"
    assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert summary.statistics.message_count == sum(counts.values())
    meta = yaml.safe_load(rosbag2[0].metadata["serialized_metadata"])
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == counts
    assert meta["message_count"] == sum(counts.values())


def test_round_trip_values_with_mcap_ros2(recording, samples):
    path, counts = recording
    with open(path, "rb") as f:
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=False)]
    joints = [d for topic, _, d in decoded if topic == "/joint_states"]
    assert len(joints) == counts["/joint_states"] == samples.traj.t.size
    np.testing.assert_array_equal([j.position[0] for j in joints], samples.traj.theta)
    stamps = np.array([j.header.stamp.sec + 1e-9 * j.header.stamp.nanosec for j in joints])
    assert np.all(np.diff(stamps) > 0)


def test_columns_fast_path_matches_full_decode(recording):
    path, _ = recording
    bag = read_bag(path)
    for topic, fields in (("/joint_states", ["header.stamp.sec", "header.stamp.nanosec", "position[0]", "effort[0]"]),
                          ("/desired_joint_states", ["header.stamp.nanosec", "position[0]"]),
                          ("/muscle_states", [f"data[{k}]" for k in range(10)])):
        messages = bag.topics[topic]
        fast = messages._fixed_layout_columns(fields)
        assert fast is not None, topic
        slow = messages.decoded()
        for name in fields:
            np.testing.assert_array_equal(fast[name], [field_value(m, name) for m in slow])


def test_columns_fall_back_when_layout_varies(tmp_path):
    """Messages of different sizes (here: joint names) are decoded one by one, with the same result."""
    path = tmp_path / "varied.mcap"
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [QosOffer()])
        for i in range(100):
            bag.write("/joint_states", serialize_message(JointState(name=["j" * (i % 7)], position=[i / 10])), i)
    topic: TopicMessages = read_bag(path).topics["/joint_states"]
    assert topic._fixed_layout_columns(["position[0]"]) is None
    np.testing.assert_array_equal(topic.columns(["position[0]"])["position[0]"], np.arange(100) / 10)


def test_truncated_file_yields_its_complete_chunks(recording, tmp_path, samples):
    path, counts = recording
    data = path.read_bytes()
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    cut = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2  # inside the fourth chunk
    truncated = tmp_path / "killed.mcap"
    truncated.write_bytes(data[:cut])
    bag = read_bag(truncated)
    assert not bag.complete and bag.rosbag2_metadata() is None
    theta = bag.topics["/joint_states"].columns(["position[0]"])["position[0]"]
    assert 0 < theta.size < counts["/joint_states"]
    np.testing.assert_array_equal(theta, samples.traj.theta[:theta.size])
    in_complete_chunks = max(c.message_end_time for c in chunks[:3])
    everything = read_bag(path).topics["/joint_states"].log_times
    assert theta.size == sum(t <= in_complete_chunks for t in everything)


def test_writer_rejects_bad_settings(tmp_path):
    with pytest.raises(InputError, match="chunk_size"):
        BagWriter(tmp_path / "a.mcap", chunk_size=0)
    with pytest.raises(InputError, match="compression"):
        BagWriter(tmp_path / "b.mcap", compression="gzip")


def test_replay_reads_muscle_states_in_the_nodes_layout():
    """runs.py's field order (no ROS import on the replay path) is the nodes' own."""
    from finger_tap.io.runs import MUSCLE_STATE_FIELDS
    from finger_tap.ros.messages import MUSCLE_STATE_FIELDS as NODES

    assert MUSCLE_STATE_FIELDS == NODES
